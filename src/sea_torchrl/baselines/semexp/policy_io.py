"""``policy.pt`` of ``recipe=semexp``: the trained global policy, frozen, for ``evaluate policy=semexp``.

:func:`save_policy` writes the trunk and goal head's weights with the input config; :func:`load_policy`
returns a :class:`SemExpPolicy`, whose :meth:`~SemExpPolicy.prepare_env` adds the
:class:`~sea_torchrl.baselines.semexp.observation.SemExpMaps` observation to an evaluation env.

Examples:
    >>> import tempfile
    >>> from pathlib import Path
    >>> from sea_torchrl.baselines.semexp.networks import make_actor_value
    >>> from sea_torchrl.baselines.semexp.recipe import SemExpPolicyConfig
    >>> cfg = SemExpPolicyConfig(grid=32, hidden=16)
    >>> path = Path(tempfile.mkdtemp()) / "policy.pt"
    >>> save_policy(path, make_actor_value(48, 32, 16), cfg, local_size=64, seed=3)
    >>> load_policy(path, local_size=64).training_seed
    3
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
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ActorValueOperator

from sea_torchrl.baselines.semexp.networks import make_actor_value
from sea_torchrl.baselines.semexp.observation import CHANNELS, SemExpMaps
from sea_torchrl.baselines.semexp.recipe import SemExpPolicyConfig
from sea_torchrl.torch_files import read_policy_file, write_policy_file

#: Format tag of ``policy.pt``.
FORMAT = "sea_torchrl.semexp.policy/1"


def save_policy(path: str | Path, model: ActorValueOperator, cfg: SemExpPolicyConfig, local_size: int,
                seed: int | None = None, recipe: str = "semexp") -> None:
    """Write the model's weights with its config, the local map size, the training seed and the recipe
    that trained it (``semexp`` or ``impact``: the same network), atomically."""
    write_policy_file(path, FORMAT, asdict(cfg), local_size, recipe, seed, "model", model)


class SemExpPolicy(TensorDictModuleBase):
    """``td -> td`` with ``goal``: the global policy at its deterministic goal (tanh of the mean).

    Card: in keys ``semexp_maps`` (from :class:`SemExpMaps`, which :meth:`prepare_env` appends) and
    ``pose``; out key ``goal`` (..., 2) in [-1, 1]. ``recipe`` and ``training_seed`` name the run for
    ``evaluate``'s JSON.
    """

    def __init__(self, model: ActorValueOperator, config: SemExpPolicyConfig, local_size: int,
                 training_seed: int | None = None, recipe: str = "semexp") -> None:
        super().__init__()
        self.config, self.local_size = config, local_size
        self.recipe, self.training_seed = recipe, training_seed
        self.net = model.get_policy_operator()
        self.in_keys, self.out_keys = ["semexp_maps", "pose"], ["goal"]

    def prepare_env(self, env: TransformedEnv) -> TransformedEnv:
        """Append the :class:`SemExpMaps` observation this policy reads to ``env`` (in place; returned)."""
        env.append_transform(SemExpMaps(self.config.grid, self.local_size))
        return env

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.net(tensordict)


def load_policy(path: str | Path, local_size: int, device: str | torch.device = "cpu",
                recipe: str = "semexp") -> SemExpPolicy:
    """The frozen policy that ``recipe`` (``semexp`` or ``impact``) saved with :func:`save_policy`, on
    ``device``.

    Raises:
        ValueError: one line naming the file: missing, unreadable, not a policy of ``recipe``, or trained on
            another local map size.
    """
    path = Path(path)
    payload = read_policy_file(path, recipe, "SemExp" if recipe == "semexp" else recipe, FORMAT, local_size)
    trained_by = payload.get("recipe", "semexp")
    if trained_by != recipe:  # one network, two recipes: the label of the results must be the right one
        raise ValueError(f"{path} was trained by recipe={trained_by}; evaluate it with policy={trained_by}")
    known = {f.name for f in fields(SemExpPolicyConfig)}
    cfg = SemExpPolicyConfig(**{k: v for k, v in payload["policy"].items() if k in known})
    model = make_actor_value(CHANNELS, cfg.grid, cfg.hidden)
    try:
        model.load_state_dict(payload["model"])
    except RuntimeError as err:
        raise ValueError(f"{path}: the weights do not fit its config ({str(err).splitlines()[0]})") from None
    policy = SemExpPolicy(model.eval().requires_grad_(False), cfg, local_size, payload.get("seed"), recipe)
    return policy.to(device)
