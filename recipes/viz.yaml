# python -m sea_torchrl.viz what=<scene|frame|rollout> seed=3 [count=3] [steps=200] [out_dir=outputs/viz]
defaults:
  - viz_schema
  - env: indoor
  - _self_
