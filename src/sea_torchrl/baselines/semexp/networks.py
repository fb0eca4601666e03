"""The SemExp-style global policy: one CNN trunk shared by a TanhNormal goal head and a value head.

The trunk follows SemExp's ``Goal_Oriented_Semantic_Policy`` in shape (not in code): a 2x max-pool, then
convolutions of 32, 64, 128 channels each followed by a 2x max-pool, two more of 64 and 32 channels, a
``hidden``-unit layer, the agent's heading as an embedding of 72 bins of 5 degrees (8 numbers), and a second
``hidden``-unit layer. SemExp's goal head is a diagonal Gaussian squashed by a sigmoid into [0, 1]^2 of its
local map; here a TanhNormal into the env's ``goal`` in [-1, 1]^2 of the local map (the same role).

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> avo = make_actor_value(channels=48, grid=32, hidden=32)
    >>> td = TensorDict({"semexp_maps": torch.zeros(3, 48, 32, 32, dtype=torch.uint8),
    ...                  "pose": torch.zeros(3, 3)}, [3])
    >>> td = avo(td)
    >>> td["goal"].shape, td["goal_log_prob"].shape, td["state_value"].shape
    (torch.Size([3, 2]), torch.Size([3]), torch.Size([3, 1]))
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import ActorValueOperator, ProbabilisticActor, TanhNormal, ValueOperator

from sea_torchrl.baselines.semexp.observation import LEVELS

#: Heading bins of the orientation embedding (SemExp: 72 bins of 5 degrees, embedded in 8 numbers).
HEADING_BINS, HEADING_EMBED = 72, 8
#: The goal's spec: (2,) in [-1, 1] (the env's ``goal`` action).
GOAL_SPEC = Bounded(-1.0, 1.0, shape=(2,))


def heading_bin(pose: torch.Tensor) -> torch.Tensor:
    """(..., 3) pose ``(x, y, theta)`` -> (...,) int64 bin of theta in [0, 72), 5 degrees each.

    Examples:
        >>> heading_bin(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, -math.pi / 2]])).tolist()
        [0, 54]
    """
    turns = torch.remainder(pose[..., 2], 2 * math.pi) / (2 * math.pi)
    return (turns * HEADING_BINS).long().clamp(0, HEADING_BINS - 1)


class Trunk(nn.Module):
    """``(semexp_maps (B, C, G, G) uint8, pose (B, 3)) -> (B, hidden)`` float32 (module docstring)."""

    def __init__(self, channels: int, grid: int, hidden: int = 256) -> None:
        super().__init__()
        if grid % 16:
            raise ValueError(f"grid must be a multiple of 16 (four 2x max-pools); got {grid}")
        layers: list[nn.Module] = [nn.MaxPool2d(2)]
        widths = (channels, 32, 64, 128)
        for a, b in zip(widths[:-1], widths[1:], strict=True):
            layers += [nn.Conv2d(a, b, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2)]
        layers += [nn.Conv2d(128, 64, 3, padding=1), nn.ReLU(), nn.Conv2d(64, 32, 3, padding=1), nn.ReLU()]
        self.maps = nn.Sequential(*layers, nn.Flatten())
        self.first = nn.Sequential(nn.Linear(32 * (grid // 16) ** 2, hidden), nn.ReLU())
        self.heading = nn.Embedding(HEADING_BINS, HEADING_EMBED)
        self.second = nn.Sequential(nn.Linear(hidden + HEADING_EMBED, hidden), nn.ReLU())

    def forward(self, maps: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        lead = maps.shape[:-3]
        x = maps.reshape(-1, *maps.shape[-3:]).float() / LEVELS
        x = self.first(self.maps(x))
        h = self.heading(heading_bin(pose.reshape(-1, pose.shape[-1])))
        return self.second(torch.cat([x, h], -1)).reshape(*lead, -1)


def make_actor_value(channels: int, grid: int, hidden: int) -> ActorValueOperator:
    """The shared trunk (writes ``hidden``), the goal head (``goal``, ``goal_log_prob``; TanhNormal in
    :data:`GOAL_SPEC`) and the value head (``state_value``) as one TorchRL ``ActorValueOperator``;
    ``get_policy_operator()`` and ``get_value_operator()`` give what ``ClipPPOLoss`` and ``GAE`` take."""
    trunk = TensorDictModule(Trunk(channels, grid, hidden), in_keys=["semexp_maps", "pose"],
                             out_keys=["hidden"])
    head = TensorDictModule(nn.Sequential(nn.Linear(hidden, 4), NormalParamExtractor()), in_keys=["hidden"],
                            out_keys=["loc", "scale"])
    actor = ProbabilisticActor(
        head,
        in_keys=["loc", "scale"],
        out_keys=["goal"],
        spec=GOAL_SPEC,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": GOAL_SPEC.space.low, "high": GOAL_SPEC.space.high},
        return_log_prob=True,
    )
    value = ValueOperator(nn.Linear(hidden, 1), in_keys=["hidden"])
    return ActorValueOperator(trunk, actor, value)
