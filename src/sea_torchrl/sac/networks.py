"""SEA's goal policy and critics for TorchRL's ``SACLoss``: a TanhNormal actor over the 2-D ``goal`` and
two Q networks, each with its own small encoder of the pooled local maps and the agent's pose.

The encoder (:class:`MapEncoder`) reads ``features`` (B, C, S, S) (:mod:`sea_torchrl.sac.features`): a
1x1 convolution (the class embedding, applied to block fractions it equals embedding then pooling), two
3x3 stride-2 convolutions (widths :data:`ENCODER_WIDTHS`), and a linear layer, joined with an MLP of
``pose_features``. No batch norm: the critics are vmapped by ``SACLoss``.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from torchrl.data import Bounded
    >>> actor, qvalue = make_actor_critic(channels=84, grid=16, hidden=64,
    ...                                   goal_spec=Bounded(-1.0, 1.0, shape=(2,)))
    >>> td = TensorDict({"features": torch.rand(3, 84, 16, 16), "pose_features": torch.rand(3, 4)}, [3])
    >>> td = qvalue(actor(td))
    >>> td["goal"].shape, bool(td["goal"].abs().max() <= 1), td["state_action_value"].shape
    (torch.Size([3, 2]), True, torch.Size([3, 1]))
"""

from __future__ import annotations

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

from sea_torchrl.sac.features import POSE_FEATURES

#: Output channels of the encoder's 1x1 class embedding and its two stride-2 3x3 convolutions.
ENCODER_WIDTHS = (16, 16, 32)


class MapEncoder(nn.Module):
    """``(features (B, C, S, S), pose_features (B, 4)[, goal (B, 2)]) -> (B, hidden)`` float32.

    Args:
        channels: C, input channels (:func:`~sea_torchrl.sac.features.map_channels`).
        grid: S, cells per side of the pooled grid (divisible by 4).
        hidden: width of the output (and of the 1x1 embedding times 2).
        extra: inputs joined to the pose (2 for a critic's goal, 0 for the actor).
    """

    def __init__(self, channels: int, grid: int, hidden: int = 256, extra: int = 0) -> None:
        super().__init__()
        if grid % 4:
            raise ValueError(f"grid must be divisible by 4 (two stride-2 convolutions); got {grid}")
        # Widths 16-16-32: the convolutions are most of an update's time (three encoders, forward and
        # backward); 32-32-64 measured 229 ms per update at batch 64, these 128 ms (bench suite=train).
        embed, mid, out = ENCODER_WIDTHS
        self.maps = nn.Sequential(
            nn.Conv2d(channels, embed, 1),
            nn.ReLU(),
            nn.Conv2d(embed, mid, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(mid, out, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.pose = nn.Sequential(nn.Linear(POSE_FEATURES + extra, 64), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(out * (grid // 4) ** 2 + 64, hidden), nn.ReLU())

    def forward(self, features: torch.Tensor, pose: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        lead = features.shape[:-3]
        maps = self.maps(features.reshape(-1, *features.shape[-3:]))
        pose = self.pose(
            torch.cat([pose, *extra], -1).reshape(-1, pose.shape[-1] + sum(e.shape[-1] for e in extra))
        )
        return self.head(torch.cat([maps, pose], -1)).reshape(*lead, -1)


class ActorNet(nn.Module):
    """``(features, pose_features) -> (loc (B, 2), scale (B, 2))`` of the goal's pre-tanh Gaussian."""

    def __init__(self, channels: int, grid: int, hidden: int = 256) -> None:
        super().__init__()
        self.encoder = MapEncoder(channels, grid, hidden)
        self.out = nn.Linear(hidden, 4)
        self.split = NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=1e-4)

    def forward(self, features: torch.Tensor, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.split(self.out(self.encoder(features, pose)))


class CriticNet(nn.Module):
    """``(features, pose_features, goal) -> Q (B, 1)``."""

    def __init__(self, channels: int, grid: int, hidden: int = 256) -> None:
        super().__init__()
        self.encoder = MapEncoder(channels, grid, hidden, extra=2)
        self.out = nn.Linear(hidden, 1)

    def forward(self, features: torch.Tensor, pose: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.out(self.encoder(features, pose, goal))


def make_actor_critic(
    channels: int, grid: int, hidden: int, goal_spec: TensorSpec
) -> tuple[ProbabilisticActor, ValueOperator]:
    """The SAC actor (writes ``goal``, TanhNormal within ``goal_spec``'s bounds) and one Q network
    (``SACLoss`` copies it into ``num_qvalue_nets``).

    Args:
        channels, grid, hidden: as :class:`MapEncoder`.
        goal_spec: the unbatched ``goal`` spec, ``Bounded(-1, 1, (2,))``.
    """
    actor_module = TensorDictModule(
        ActorNet(channels, grid, hidden), in_keys=["features", "pose_features"], out_keys=["loc", "scale"]
    )
    actor = ProbabilisticActor(
        actor_module,
        in_keys=["loc", "scale"],
        out_keys=["goal"],
        spec=goal_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": goal_spec.space.low, "high": goal_spec.space.high},
        return_log_prob=False,
    )
    qvalue = ValueOperator(
        CriticNet(channels, grid, hidden),
        in_keys=["features", "pose_features", "goal"],
        out_keys=["state_action_value"],
    )
    return actor, qvalue
