"""``recipe=impact``: the SemExp-style global policy trained with PPO on the impact reward (Bigazzi et al.,
2022): how much each low-level step changes a learned feature of the depth view, divided by the square root
of the agent's visits to its 25 cm cell this episode.

The global policy, its observation and PPO are ``recipe=semexp``'s (:mod:`sea_torchrl.baselines.semexp`);
this package adds the feature and its RIDE-style training (:mod:`~sea_torchrl.baselines.impact.dynamics`),
the reward transforms (:mod:`~sea_torchrl.baselines.impact.reward`), the recipe's config and the learner.
``docs/baselines.md`` says what it keeps from the paper and what it changes.
"""

from sea_torchrl.baselines.impact.dynamics import ImpactDynamics, depth_frames
from sea_torchrl.baselines.impact.learner import ImpactLearner
from sea_torchrl.baselines.impact.recipe import ImpactConfig, ImpactRecipe
from sea_torchrl.baselines.impact.reward import (
    ImpactReward,
    ImpactTracker,
    TransitionStore,
    add_impact_reward,
    impact_reward,
)

__all__ = [
    "ImpactConfig",
    "ImpactDynamics",
    "ImpactLearner",
    "ImpactRecipe",
    "ImpactReward",
    "ImpactTracker",
    "TransitionStore",
    "add_impact_reward",
    "depth_frames",
    "impact_reward",
]
