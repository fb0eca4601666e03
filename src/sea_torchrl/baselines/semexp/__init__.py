"""``recipe=semexp``: the SemExp-style global policy trained with PPO on the explored-area reward.

A CNN over the downsampled full map (obstacle, explored, visited, agent, semantic channels:
:func:`semexp_maps`) picks the long-term goal that the FMM controller drives to, as SemExp's global policy
does; it learns with TorchRL's ``ClipPPOLoss`` and ``GAE`` (:mod:`~sea_torchrl.baselines.semexp.loop`), its
reward the increase of explored area (:class:`ExploredAreaReward`). ``docs/baselines.md`` says what it keeps
from SemExp and what it changes.
"""

from sea_torchrl.baselines.semexp.networks import make_actor_value
from sea_torchrl.baselines.semexp.observation import ExploredAreaReward, SemExpMaps, semexp_maps
from sea_torchrl.baselines.semexp.policy_io import SemExpPolicy, load_policy, save_policy
from sea_torchrl.baselines.semexp.recipe import PPOConfig, SemExpPolicyConfig, SemExpRecipe

__all__ = [
    "ExploredAreaReward",
    "PPOConfig",
    "SemExpMaps",
    "SemExpPolicy",
    "SemExpPolicyConfig",
    "SemExpRecipe",
    "load_policy",
    "make_actor_value",
    "save_policy",
    "semexp_maps",
]
