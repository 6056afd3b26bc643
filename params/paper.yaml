# paper: the paper's settings (docs/design.md), protocol as its text.
figures_dir: figures
common:
  seed: 0
  episode: terminate
  objective: mean
notebooks:
  01_signature_demo: {generations: 200, rollouts: 10}
  02_me_last: &me_last {generations: 3000, checkpoint_every: 250}
  03_cvt_sig: &cvt_sig {generations: 3000, checkpoint_every: 250, cvt_samples: 100000}
  04_rl_baselines: {agents_per_method: 12, timestep_cap: 300000, chunk_timesteps: 10000,
                    solve_episodes: 100, require_solved: true}
  05_robustness: &robustness {rollouts: 10, grid_shape: [20, 20], gravity_range: [0, 100],
                                pole_length_range: [0, 10]}
  06_table1: {compare_profile: paper_fixed_horizon}
  # the seed study: steps 02, 03 and 05 again with each seed (seed 0: the main run)
  07_seeds: {seeds: &seeds [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness}
  # issue 11: the protocol sweep; training variants at paper scale, one seed each
  08_protocols: {robustness: *robustness, seeds: *seeds, combine: true,
                 training: [{max_steps: 1000}, {sig_time: seconds}, {sig_time: none},
                            {sig_basepoint: false}]}
  # issue 22: robust populations; teams, single agents and the robustness-aware search over
  # every seed, the stepping stones (PPO fine-tuning, about 5 min per seed here) over five
  09_populations: {seeds: *seeds, me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness,
                   stepping: {seeds: [0, 1, 2, 3, 4], timesteps: 10240},
                   randomised: {seeds: *seeds, ppo_agents: 4, ppo_timesteps: 100000}}
  # issue 36: floors, reference controllers, the calibrated grid, gap closed, positive controls
  10_challenge: {seeds: *seeds, calibrated_seeds: [0, 1, 2, 3, 4], me_last: *me_last,
                 cvt_sig: *cvt_sig, robustness: *robustness,
                 cvt_sig_fit: {warm_up: 100}}
  # issue 17: the claims on every environment (each environment's own profile: steps 02-07)
  11_generalise: {compare_profiles: {CartPole-v1: paper, Acrobot-v1: acrobot,
                                     MountainCar-v0: mountain_car, Pendulum-v1: pendulum}}
