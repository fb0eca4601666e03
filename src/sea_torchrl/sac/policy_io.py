"""``policy.pt``: SEA's trained goal policy, frozen, with what it needs to rebuild itself.

:func:`save_policy` writes the actor's weights and its input config; :func:`load_policy` returns a module
that writes ``goal`` from an env's tensordict (features, then the actor), ready for
``evaluate policy=sac checkpoint=PATH``; a bad or mismatched file is refused in one line naming it.

Examples:
    >>> import tempfile, torch
    >>> from pathlib import Path
    >>> from sea_torchrl.sac.recipe import PolicyConfig
    >>> path = Path(tempfile.mkdtemp()) / "policy.pt"
    >>> cfg = PolicyConfig(hidden=32)
    >>> features, actor = make_policy_modules(cfg, local_size=64)
    >>> save_policy(path, actor, cfg, local_size=64)
    >>> policy = load_policy(path, local_size=64)
    >>> load_policy(path, local_size=128)
    Traceback (most recent call last):
    ...
    ValueError: ...policy.pt was trained on 64 x 64 local maps; this run's mapping.local_size is 128
"""

from __future__ import annotations

from dataclasses import asdict, fields
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor

from sea_torchrl.sac.features import PolicyFeatures, map_channels
from sea_torchrl.sac.networks import make_actor_critic
from sea_torchrl.sac.recipe import PolicyConfig
from sea_torchrl.torch_files import read_policy_file, write_policy_file

#: Format tag of ``policy.pt``.
FORMAT = "sea_torchrl.sac.policy/1"
#: The goal's spec: (2,) in [-1, 1] (the env's ``goal`` action).
GOAL_SPEC = Bounded(-1.0, 1.0, shape=(2,))


def make_policy_modules(cfg: PolicyConfig, local_size: int) -> tuple[PolicyFeatures, ProbabilisticActor]:
    """The parameterless feature module and a freshly initialised actor for ``local_size`` maps."""
    features = PolicyFeatures(cfg.block, cfg.use_cmplt, cfg.use_conf)
    channels = map_channels(cfg.use_cmplt, cfg.use_conf)
    actor, _ = make_actor_critic(channels, local_size // cfg.block, cfg.hidden, GOAL_SPEC)
    return features, actor


def save_policy(path: str | Path, actor: ProbabilisticActor, cfg: PolicyConfig, local_size: int,
                recipe: str = "sac", seed: int | None = None) -> None:
    """Write the actor's weights with its config, the recipe's name and the training seed, atomically."""
    write_policy_file(path, FORMAT, asdict(cfg), local_size, recipe, seed, "actor", actor)


class GoalPolicy(TensorDictModuleBase):
    """``td -> td`` with ``goal``: the features, then the actor at its deterministic goal (tanh of the mean).

    Card: in keys those of :class:`~sea_torchrl.sac.features.PolicyFeatures`; out key ``goal`` (..., 2).
    ``recipe`` and ``training_seed``: the recipe that trained it and its seed (None: not recorded).
    """

    def __init__(self, features: PolicyFeatures, actor: ProbabilisticActor, config: PolicyConfig,
                 recipe: str = "sac", training_seed: int | None = None) -> None:
        super().__init__()
        self.config = config  # which maps it reads (evaluate checks that completion is on when it needs it)
        self.recipe, self.training_seed = recipe, training_seed  # evaluate's "method" and "training_seed"
        self.net = TensorDictSequential(features, actor)
        self.in_keys, self.out_keys = features.in_keys, ["goal"]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.net(tensordict)


def load_policy(path: str | Path, local_size: int, device: str | torch.device = "cpu") -> GoalPolicy:
    """The frozen policy saved by :func:`save_policy`, on ``device``.

    Raises:
        ValueError: one line naming the file: missing, unreadable, not a policy of this package, or trained
            on another local map size.
    """
    path = Path(path)
    payload = read_policy_file(path, "sac", "SAC", FORMAT, local_size)
    known = {f.name for f in fields(PolicyConfig)}
    cfg = PolicyConfig(**{k: v for k, v in payload["policy"].items() if k in known})
    features, actor = make_policy_modules(cfg, local_size)
    try:
        actor.load_state_dict(payload["actor"])
    except RuntimeError as err:
        raise ValueError(
            f"{path}: the actor's weights do not fit its config ({str(err).splitlines()[0]})"
        ) from None
    # Files written before the recipe and seed were recorded read as recipe "sac", seed unknown.
    policy = GoalPolicy(features, actor.eval().requires_grad_(False), cfg, payload.get("recipe", "sac"),
                        payload.get("seed"))
    return policy.to(device)
