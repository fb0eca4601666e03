# python -m sea_torchrl.calibrate [episodes=8] [steps=300] [env.split=val] [env.noise.flip_prob=0.05]
defaults:
  - calibrate_schema
  - env: indoor
  - _self_

env:
  split: val
