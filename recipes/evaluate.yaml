# python -m sea_torchrl.evaluate policy=<random|nearest_frontier|utility_frontier|confidence_frontier|sac>
#   split=val episodes=20 (confidence_frontier: completion.enabled=true)
defaults:
  - evaluate_schema
  - env: indoor
  - _self_

env:
  num_envs: 10  # episodes run as one batch of this many envs
