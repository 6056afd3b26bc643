# smoke: every notebook in seconds; used by the tests (tests/test_notebooks.py).
common:
  seed: 0
  episode: terminate
  objective: mean
notebooks:
  01_signature_demo: {generations: 4, rollouts: 2}
  02_me_last: &me_last {generations: 12, checkpoint_every: 5}
  03_cvt_sig: &cvt_sig {generations: 12, checkpoint_every: 5, cvt_samples: 2000}
  04_rl_baselines: {agents_per_method: 1, timestep_cap: 1000, chunk_timesteps: 1000,
                    solve_episodes: 100, require_solved: false}
  05_robustness: &robustness {rollouts: 2, grid_shape: [4, 5], gravity_range: [0, 100],
                                pole_length_range: [0, 10]}
  06_table1: {}
  # the seed study: steps 02, 03 and 05 again with each seed (seed 0: the main run)
  07_seeds: {seeds: &seeds [0, 1], me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness}
  08_protocols: {robustness: *robustness, seeds: *seeds, training: [{sig_time: none}], combine: true}
  09_populations: {seeds: *seeds, me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness,
                   stepping: {seeds: [0, 1], timesteps: 64, team_limit: 2},
                   randomised: {seeds: [0, 1], ppo_agents: 2, ppo_timesteps: 64},
                   rl_resamples: 200}
  # issue 36: floors, reference controllers, the calibrated grid, gap closed, positive controls
  10_challenge: {seeds: *seeds, search_shape: [3, 3], search_rollouts: 1,
                 calibrated_seeds: *seeds, me_last: *me_last, cvt_sig: *cvt_sig,
                 robustness: *robustness,
                 cvt_sig_fit: {warm_up: 40}}
  11_generalise: {compare_profiles: {CartPole-v1: smoke, Pendulum-v1: smoke_envs}}
