"""``recipe=impact``'s learner: ``recipe=semexp``'s PPO learner, on envs rewarded by impact, that also trains
the impact feature ``phi`` after each rollout.

After the PPO update of a rollout, every low-level transition the rollout's envs made (kept by the
:class:`~sea_torchrl.baselines.impact.reward.TransitionStore`) is used once, in shuffled minibatches of
``recipe.impact.batch_size``, for Adam steps on RIDE's inverse + forward losses; then the store is emptied.
``phi`` and its optimiser are saved with the PPO state, so a resumed run continues exactly.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from sea_torchrl.baselines.impact.dynamics import ImpactDynamics
from sea_torchrl.baselines.impact.recipe import ImpactRecipe
from sea_torchrl.baselines.impact.reward import TransitionStore, add_impact_reward
from sea_torchrl.baselines.semexp.loop import Learner, make_semexp_env
from sea_torchrl.config import RunConfig

#: The dynamics losses, logged as ``train/<name>``.
DYNAMICS_TERMS = ("inverse", "forward")


class ImpactLearner(Learner):
    """PPO of the global policy (:class:`~sea_torchrl.baselines.semexp.loop.Learner`) and ``phi``'s training
    (module docstring)."""

    REWARD_LOG = "r_impact"

    def __init__(self, recipe: ImpactRecipe) -> None:
        super().__init__(recipe)
        i = recipe.impact
        self.dynamics = ImpactDynamics(i.frame, i.features)
        self.dynamics_optimizer = torch.optim.Adam(self.dynamics.parameters(), lr=i.lr)
        self.store = TransitionStore()

    def make_env(self, cfg: RunConfig, seed: int) -> TransformedEnv:
        """:func:`~sea_torchrl.baselines.semexp.loop.make_semexp_env` with the impact reward in place of the
        explored-area one (its ``reward`` is overwritten by :class:`ImpactReward`, appended last)."""
        i = self.recipe.impact
        env = make_semexp_env(cfg, self.recipe, seed)
        return add_impact_reward(env, self.dynamics.to(cfg.device), self.store, i.coeff, i.cell_size, i.frame)

    def update(self, rollout: TensorDictBase, generator: torch.Generator) -> list[dict[str, float]]:
        """The PPO update, then one pass of dynamics steps over the rollout's transitions; each PPO step's
        losses with the pass's mean dynamics losses."""
        losses = super().update(rollout, generator)
        dynamics = self.train_dynamics(generator)
        return [{**row, **dynamics} for row in losses]

    def train_dynamics(self, generator: torch.Generator) -> dict[str, float]:
        """Adam steps on the stored transitions (each used once), then the store emptied; the mean losses."""
        if not len(self.store):
            return dict.fromkeys(DYNAMICS_TERMS, 0.0)
        i, device = self.recipe.impact, next(self.dynamics.parameters()).device
        before, action, after = (t.to(device) for t in self.store.tensors())
        self.store.clear()
        sums = dict.fromkeys(DYNAMICS_TERMS, 0.0)
        batches = torch.randperm(action.numel(), generator=generator).split(i.batch_size)
        for index in batches:
            out = self.dynamics.losses(before[index], action[index], after[index])
            total = out["inverse"] + i.forward_coeff * out["forward"]
            self.dynamics_optimizer.zero_grad(set_to_none=True)
            total.backward()
            self.dynamics_optimizer.step()
            for k in DYNAMICS_TERMS:
                sums[k] += float(out[k].detach())
        return {k: v / len(batches) for k, v in sums.items()}

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "dynamics": self.dynamics.state_dict(),
                "dynamics_optimizer": self.dynamics_optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.dynamics.load_state_dict(state["dynamics"])
        self.dynamics_optimizer.load_state_dict(state["dynamics_optimizer"])
