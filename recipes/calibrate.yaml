# python -m sea_torchrl.calibrate [episodes=8] [steps=300] [env.split=val] [env.noise.flip_prob=0.05]
defaults:
  - calibrate_schema
  - env: indoor
  - _self_
  # runs in the current folder: no log file or .hydra folder left behind
  - override hydra/job_logging: disabled

env:
  split: val

hydra:
  output_subdir: null
  run:
    dir: .
