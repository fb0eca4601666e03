# python -m sea_torchrl.bench suite=<sim|render|mapping|planner|completion|train> [sizes=[16,64]] [steps=60]
#   [planner_sizes=[16,64]] [periods=4] [device=cuda]   (sizes: every table of sim and mapping)
defaults:
  - bench_schema
  - env: indoor
  - _self_
