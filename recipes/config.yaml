defaults:
  - base_config
  - env: indoor
  - _self_
