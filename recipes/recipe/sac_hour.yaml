# @package _global_
# recipe=sac_hour: the first real test of SEA's SAC, about an hour on 2 CPU cores (docs/sac.md, results).
defaults:
  - /recipe_schema/sac_hour@recipe
  - _self_

recipe:
  name: sac_hour
  total_frames: 9600
  frames_per_batch: 32
  init_random_frames: 960
  checkpoint_every: 960
  eval_episodes: 50
  eval_baselines: [random, nearest_frontier]
  optim:
    utd: 1.0
env:
  num_envs: 8
  num_scenes: 32
completion:
  enabled: true
