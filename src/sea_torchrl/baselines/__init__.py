"""The learned baselines of the study (issue 16), one subpackage each, each a ``train recipe=<name>``.

- :mod:`sea_torchrl.baselines.semexp`: the SemExp-style global policy (a CNN over the downsampled full map
  picking a long-term goal), trained with PPO on the increase of explored area (docs/baselines.md).
"""
