# quick: the whole story in minutes, for exploring and changing things.
common:
  seed: 0
  episode: terminate
  objective: mean
notebooks:
  01_signature_demo: {generations: 100, rollouts: 10}
  02_me_last: {generations: 300, checkpoint_every: 100}
  03_cvt_sig: {generations: 300, checkpoint_every: 100, cvt_samples: 20000}
