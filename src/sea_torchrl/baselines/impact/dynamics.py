"""The learned feature of the impact reward: a depth encoder trained by inverse and forward dynamics.

The impact of a step is how much it changes a learned feature of the view (Bigazzi et al., 2022, after
RIDE, Raileanu and Rocktaschel, 2020). :class:`ImpactDynamics` is that feature, ``phi``: a small CNN over
the depth frame, average-pooled to ``frame x frame`` and scaled by the camera's range. As in RIDE, it learns
from the agent's own low-level transitions ``(depth_t, action_t, depth_t+1)`` with two heads: the inverse
model predicts the action from ``(phi_t, phi_t+1)`` (cross-entropy), the forward model predicts
``phi_t+1`` from ``(phi_t, action_t)`` (squared error, the target not detached, as RIDE). A feature
trained so changes where the agent's actions change the view and stays still where they do not (a turn in
front of a blank wall barely moves it).

Examples:
    >>> import torch
    >>> phi = ImpactDynamics(frame=16, features=8)
    >>> small = depth_frames(torch.rand(3, 1, 64, 64) * 5, frame=16, max_depth=5.0)
    >>> small.shape, phi.features(small).shape
    (torch.Size([3, 1, 16, 16]), torch.Size([3, 8]))
    >>> sorted(phi.losses(small, torch.tensor([0, 1, 2]), small))
    ['forward', 'inverse']
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

#: Low-level actions of the simulator (forward, turn left, turn right).
NUM_ACTIONS = 3


def depth_frames(depth: torch.Tensor, frame: int, max_depth: float) -> torch.Tensor:
    """(N, 1, h, w) float32 depth, metres -> (N, 1, frame, frame) float32 in [0, 1]: averaged over blocks
    (``frame`` divides ``h`` and ``w``), divided by ``max_depth``.

    Raises:
        ValueError: ``frame`` does not divide the image, naming both.
    """
    h, w = depth.shape[-2:]
    if h % frame or w % frame:
        raise ValueError(f"impact frame ({frame}) must divide the depth image ({h} x {w})")
    pooled = F.avg_pool2d(depth, (h // frame, w // frame))
    return (pooled / max_depth).clamp_(0.0, 1.0)


class ImpactDynamics(nn.Module):
    """``phi`` and its two training heads (module docstring).

    Args:
        frame: side of the pooled depth frame (a multiple of 4).
        features: size of ``phi``.
    """

    def __init__(self, frame: int = 32, features: int = 64) -> None:
        super().__init__()
        if frame % 4:
            raise ValueError(f"impact frame must be a multiple of 4 (two stride-2 convolutions); got {frame}")
        self.encoder = nn.Sequential(
            nn.Conv2d(1, 16, 3, stride=2, padding=1), nn.ELU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ELU(),
            nn.Flatten(), nn.Linear(32 * (frame // 4) ** 2, features),
        )
        self.inverse = nn.Sequential(nn.Linear(2 * features, 128), nn.ReLU(), nn.Linear(128, NUM_ACTIONS))
        self.forward_model = nn.Sequential(nn.Linear(features + NUM_ACTIONS, 128), nn.ReLU(),
                                           nn.Linear(128, features))

    def features(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, 1, frame, frame) -> (B, features) float32: ``phi``."""
        return self.encoder(frames)

    def losses(self, before: torch.Tensor, action: torch.Tensor, after: torch.Tensor,
               ) -> dict[str, torch.Tensor]:
        """RIDE's two losses on a batch of transitions: frames (B, 1, frame, frame) before and after, the
        low-level ``action`` (B,) int64 in between; scalar ``inverse`` (cross-entropy) and ``forward``
        (mean squared error over the features)."""
        phi0, phi1 = self.features(before), self.features(after)
        logits = self.inverse(torch.cat([phi0, phi1], -1))
        onehot = F.one_hot(action.long(), NUM_ACTIONS).to(phi0.dtype)
        predicted = self.forward_model(torch.cat([phi0, onehot], -1))
        return {"inverse": F.cross_entropy(logits, action.long()),
                "forward": 0.5 * (predicted - phi1).pow(2).sum(-1).mean()}


__all__ = ["ImpactDynamics", "NUM_ACTIONS", "depth_frames"]
