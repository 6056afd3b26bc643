# quick: the whole story in minutes, for exploring and changing things.
common:
  seed: 0
  episode: terminate
  objective: mean
notebooks:
  01_signature_demo: {generations: 100, rollouts: 10}
  02_me_last: &me_last {generations: 300, checkpoint_every: 100}
  03_cvt_sig: &cvt_sig {generations: 300, checkpoint_every: 100, cvt_samples: 20000}
  04_rl_baselines: {agents_per_method: 2, timestep_cap: 200000, chunk_timesteps: 10000,
                    solve_episodes: 100, require_solved: true}
  05_robustness: &robustness {rollouts: 10, grid_shape: [20, 20], gravity_range: [0, 100],
                                pole_length_range: [0, 10]}
  06_table1: {}
  # the seed study: steps 02, 03 and 05 again with each seed (seed 0: the main run)
  07_seeds: {seeds: &seeds [0, 1, 2], me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness}
  08_protocols: {robustness: *robustness, seeds: *seeds, training: [{sig_time: none}], combine: true}
  09_populations: {seeds: *seeds, me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness,
                   stepping: {seeds: [0, 1, 2], timesteps: 4096},
                   randomised: {seeds: [0, 1, 2], ppo_agents: 2, ppo_timesteps: 20000}}
  # issue 36: floors, reference controllers, the calibrated grid, gap closed, positive controls
  10_challenge: {seeds: *seeds, me_last: *me_last, cvt_sig: *cvt_sig,
                 robustness: *robustness,
                 cvt_sig_fit: {warm_up: 100}}
