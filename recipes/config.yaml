# Base config of the project: run-wide settings and the simulator (env group).
# Every field and its meaning: sea_torchrl.config.RunConfig / EnvConfig.
defaults:
  - run_schema
  - env: indoor
  - _self_
