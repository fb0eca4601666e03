# Base config of the project: run-wide settings and the simulator (env group).
# Every field and its meaning: sea_torchrl.config.RunConfig / EnvConfig (python -m sea_torchrl.<entry> --help).
# Every entry point runs through sea_torchrl.cli, which turns hydra's run folder, .hydra folder and log off
# unless the command line asks for them (hydra.run.dir=DIR, hydra.output_subdir=.hydra, hydra/job_logging=default).
defaults:
  - run_schema
  - env: indoor
  - _self_
