# python -m sea_torchrl.episodes split=<train|val|test> [out=PATH]: write a split's episode file
# Every field and its meaning: sea_torchrl.episodes.EpisodesConfig (env.house.* for other houses).
defaults:
  - episodes_schema
  - env: indoor
  - _self_
