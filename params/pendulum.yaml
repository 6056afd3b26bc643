# pendulum: issue 17's experiment on Pendulum-v1 at the paper's scale (docs/design.md,
# "Other environments"): steps 02-07 with the environment's own descriptor, path, RL pool
# (SAC, TD3 and TQC, rl-baselines3-zoo's hyperparameters) and challenge axes.
common:
  seed: 0
  env: Pendulum-v1
  episode: terminate
  objective: mean
notebooks:
  02_me_last: &me_last {generations: 3000, checkpoint_every: 250}
  03_cvt_sig: &cvt_sig {generations: 3000, checkpoint_every: 250, cvt_samples: 100000}
  # RL-All of equal standing (docs/design.md, "Contestants of equal standing"): 12 agents,
  # 4 per method, each from its own seed, solved as every environment's pool is solved
  04_rl_baselines: {agents_per_method: 4, timestep_cap: 40000, chunk_timesteps: 2000,
                    solve_episodes: 100, solve_share: 0.5, require_solved: true}
  05_robustness: &robustness {rollouts: 10, grid_shape: [20, 20]}
  06_table1: {}
  07_seeds: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], me_last: *me_last, cvt_sig: *cvt_sig,
             robustness: *robustness}
  # issue 36: floors, reference controllers, the calibrated grid, gap closed, and this
  # profile's positive controls (no step 09 here): robustness-aware runs of five seeds and
  # an RL pool trained on randomised physics;
  # the calibrated challenge: five seeds on the calibrated grid, against robustness-aware
  # runs on its ranges
  10_challenge: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], control_seeds: [0, 1, 2, 3, 4],
                 calibrated_seeds: [0, 1, 2, 3, 4], me_last: *me_last, cvt_sig: *cvt_sig,
                 robustness: *robustness,
                 cvt_sig_fit: {warm_up: 100},
                 # the RL positive control: RL-All's SAC trained on randomised physics for the
                 # zoo's budget
                 rl_dr: {method: SAC, agents: 4, timesteps: 20000}}
