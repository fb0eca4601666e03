# @package _global_
# recipe=sac: SEA's goal policy with SAC (TorchRL Collector + SACLoss), then val against random goals.
# Every field, its doc and its check: sea_torchrl.sac.recipe.SACRecipe. Override as recipe.<field>=<value>,
# e.g. recipe.total_frames=3200 recipe.optim.lr=1e-4; the reward's weights are reward.* (RewardConfig).
# Default: 480 decisions on 4 envs, a few minutes on 2 CPU cores (docs/sac.md).
defaults:
  - /recipe_schema/sac@recipe
  - _self_

recipe:
  name: sac
completion:
  enabled: true  # SEA reads m_cmplt and m_conf, and its reward dASCC and c(goal)
