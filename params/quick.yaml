# quick: the whole story in minutes, for exploring and changing things.
common:
  seed: 0
  episode: terminate
  objective: mean
notebooks:
  01_signature_demo: {generations: 100, rollouts: 10}
  02_me_last: {generations: 300, checkpoint_every: 100}
  03_cvt_sig: {generations: 300, checkpoint_every: 100, cvt_samples: 20000}
  04_rl_baselines: {agents_per_method: 2, timestep_cap: 200000, chunk_timesteps: 10000,
                    solve_episodes: 100, require_solved: true}
  05_robustness: {rollouts: 10, grid_shape: [20, 20]}
  06_table1: {}
