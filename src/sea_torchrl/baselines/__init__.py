"""The learned baselines of the study (issue 16), one subpackage each, each a ``train recipe=<name>``.

- :mod:`sea_torchrl.baselines.semexp`: the SemExp-style global policy (a CNN over the downsampled full map
  picking a long-term goal), trained with PPO on the increase of explored area (docs/baselines.md).
- :mod:`sea_torchrl.baselines.impact`: the same policy and PPO on the impact reward (the change of a learned
  feature of the depth view over the square root of a visit count, Bigazzi et al.).
"""
