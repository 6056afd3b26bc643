# paper: the paper's settings (DESIGN.md, "The experiment, in numbers"), protocol as its text.
figures_dir: figures
common:
  seed: 0
  episode: terminate
  objective: mean
notebooks:
  01_signature_demo: {generations: 200, rollouts: 10}
  02_me_last: {generations: 3000, checkpoint_every: 250}
  03_cvt_sig: {generations: 3000, checkpoint_every: 250, cvt_samples: 100000}
  04_rl_baselines: {agents_per_method: 12, timestep_cap: 300000, chunk_timesteps: 10000,
                    solve_episodes: 100, require_solved: true}
  05_robustness: {rollouts: 10, grid_shape: [20, 20]}
  06_table1: {compare_profile: paper_fixed_horizon}
