# paper_fixed_horizon: the paper's settings with every episode stepped 500 times
# (rewards as gymnasium gives them when `terminated` is ignored).
common:
  seed: 0
  episode: fixed_horizon
  objective: mean
notebooks:
  01_signature_demo: {generations: 200, rollouts: 10}
  02_me_last: &me_last {generations: 3000, checkpoint_every: 250}
  03_cvt_sig: &cvt_sig {generations: 3000, checkpoint_every: 250, cvt_samples: 100000}
  # RL training does not depend on the protocol: RL-All is the paper profile's
  04_rl_baselines: {reuse_profile: paper}
  05_robustness: &robustness {rollouts: 10, grid_shape: [20, 20], gravity_range: [0, 100],
                                pole_length_range: [0, 10]}
  06_table1: {compare_profile: paper}
  # the seed study: steps 02, 03 and 05 again with each seed (seed 0: the main run)
  07_seeds: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], me_last: *me_last, cvt_sig: *cvt_sig, robustness: *robustness}
  # issue 11: the protocol sweep; two training variants (each a fixed-horizon QD run plus
  # its fixed-horizon profiles under two protocols, several minutes), and no seed study
  # under the best variant (10 seeds' 1,045 agents re-profiled: about 40 minutes here)
  08_protocols: {robustness: *robustness, combine: true, seeds: [],
                 training: [{max_steps: 1000}, {sig_time: none}]}
  # issue 22: robust populations; the PPO parts on the main seed only (fixed-horizon
  # profiles cost ten times the terminating ones)
  09_populations: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], me_last: *me_last, cvt_sig: *cvt_sig,
                   robustness: *robustness, stepping: {seeds: [0], timesteps: 10240},
                   randomised: {seeds: [0], ppo_agents: 4, ppo_timesteps: 100000}}
