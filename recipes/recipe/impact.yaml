# @package _global_
# recipe=impact: the SemExp-style global policy (CNN over the downsampled full map), PPO on the impact reward
# (the change of a learned depth feature per low-level step, over the square root of a 25 cm visit count).
# Every field, its doc and its check: sea_torchrl.baselines.impact.recipe.ImpactRecipe (recipe=semexp's
# fields and recipe.impact.*). Override as recipe.<field>=<value>, e.g. recipe.impact.coeff=0.05.
# Default: 320 decisions (4 rollouts of 4 envs x 20 periods), completion off (the policy never reads it).
defaults:
  - /recipe_schema/impact@recipe
  - _self_

recipe:
  name: impact
env:
  num_envs: 4
completion:
  enabled: false  # the policy reads no completed map; evaluate turns it on to score CovC / ASCC
