"""SEA's long-term-goal policy trained with SAC (paper III.C), as ``train recipe=sac``.

- :mod:`~sea_torchrl.sac.features`: what the policy sees (pooled class fractions of the local maps, pose).
- :mod:`~sea_torchrl.sac.networks`: the TanhNormal actor over ``goal`` and the Q networks.
- :mod:`~sea_torchrl.sac.buffer`: the memmap replay buffer with uint8 features.
- :mod:`~sea_torchrl.sac.loop`: Collector -> buffer -> SACLoss -> SoftUpdate, resumable.
- :mod:`~sea_torchrl.sac.run`: the recipe (train, evaluate against random goals, report).
- :mod:`~sea_torchrl.sac.policy_io`: ``policy.pt`` for ``evaluate policy=sac checkpoint=PATH``.
The reward is the env's :class:`~sea_torchrl.transforms.SEAReward`.
"""

from sea_torchrl.sac.buffer import QuantizeFeatures, open_replay_buffer
from sea_torchrl.sac.features import PolicyFeatures, block_class_fractions
from sea_torchrl.sac.loop import Learner, make_train_env
from sea_torchrl.sac.networks import ActorNet, CriticNet, MapEncoder, make_actor_critic
from sea_torchrl.sac.policy_io import GoalPolicy, load_policy, save_policy
from sea_torchrl.sac.recipe import OptimConfig, PolicyConfig, ReplayConfig, SACRecipe

__all__ = [
    "ActorNet",
    "CriticNet",
    "GoalPolicy",
    "Learner",
    "MapEncoder",
    "OptimConfig",
    "PolicyConfig",
    "PolicyFeatures",
    "QuantizeFeatures",
    "ReplayConfig",
    "SACRecipe",
    "block_class_fractions",
    "load_policy",
    "make_actor_critic",
    "make_train_env",
    "open_replay_buffer",
    "save_policy",
]
