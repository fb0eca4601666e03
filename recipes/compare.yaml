# python -m sea_torchrl.compare baseline=<evaluate JSON> runs=[<evaluate JSON>,...] [resamples=10000]
#   [level=0.95] [seed=0] [out_dir=outputs/compare]
defaults:
  - compare_schema
  - _self_
  # runs in the current folder: no log file or .hydra folder left behind (its outputs go to out_dir)
  - override hydra/job_logging: disabled

hydra:
  output_subdir: null
  run:
    dir: .
