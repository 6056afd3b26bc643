# smoke_envs: steps 02-07 on Pendulum-v1 (the continuous one) in seconds; used by the tests
# (tests/test_notebooks.py). Any other environment's profile differs only in `env` and scale.
common:
  seed: 0
  env: Pendulum-v1
  episode: terminate
  objective: mean
notebooks:
  02_me_last: &me_last {generations: 12, checkpoint_every: 5}
  03_cvt_sig: &cvt_sig {generations: 12, checkpoint_every: 5, cvt_samples: 2000}
  04_rl_baselines: {agents_per_method: 1, timestep_cap: 200, chunk_timesteps: 200,
                    solve_episodes: 10, solve_share: 0.5, require_solved: false}
  05_robustness: &robustness {rollouts: 2, grid_shape: [4, 5]}
  06_table1: {}
  07_seeds: {seeds: [0, 1], me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness}
  # issue 36: floors, reference controllers, the calibrated grid, gap closed, positive controls
  10_challenge: {seeds: [0, 1], search_shape: [3, 3], search_rollouts: 1, control_seeds: [0, 1],
                 calibrated_seeds: [0, 1],
                 me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness,
                 cvt_sig_fit: {warm_up: 40}, rl_dr: {method: SAC, agents: 2, timesteps: 200}}
