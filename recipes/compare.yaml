# python -m sea_torchrl.compare baseline=<evaluate JSON> runs=[<evaluate JSON>,...] [resamples=10000]
#   [level=0.95] [seed=0] [out_dir=outputs/compare]
defaults:
  - compare_schema
  - _self_
