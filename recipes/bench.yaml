# python -m sea_torchrl.bench suite=<sim|render|mapping|planner|completion> [sizes=[1,16,64,256]] [steps=60]
#   [planner_sizes=[16,64]] [periods=4] [device=cuda]
defaults:
  - bench_schema
  - env: indoor
  - _self_
  # runs in the current folder: no log file or .hydra folder left behind
  - override hydra/job_logging: disabled

hydra:
  output_subdir: null
  run:
    dir: .
