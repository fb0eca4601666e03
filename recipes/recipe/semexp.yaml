# @package _global_
# recipe=semexp: the SemExp-style global policy (CNN over the downsampled full map), PPO on explored area.
# Every field, its doc and its check: sea_torchrl.baselines.semexp.recipe.SemExpRecipe. Override as
# recipe.<field>=<value>, e.g. recipe.total_frames=8000 recipe.optim.lr=1e-4 (docs/baselines.md).
# Default: 320 decisions (4 rollouts of 4 envs x 20 periods), completion off (the policy never reads it).
defaults:
  - /recipe_schema/semexp@recipe
  - _self_

recipe:
  name: semexp
env:
  num_envs: 4
completion:
  enabled: false  # SemExp reads no completed map; evaluate turns it on to score CovC / ASCC
