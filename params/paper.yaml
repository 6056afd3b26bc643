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
