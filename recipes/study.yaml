# python -m sea_torchrl.study [status] plan=<smoke|table1|table2|tune_sea|tune_semexp> [budget=200000]
#   [seeds=[0,1,2]] [episodes=100]   (plans: sea_torchrl.study.plans; docs/study.md)
defaults:
  - study_schema
  - _self_
