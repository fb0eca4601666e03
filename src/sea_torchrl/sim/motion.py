"""Agent motion on a navigable grid: discrete actions, collision checks, start sampling.

Pure batched functions over ``[N]`` agents living in a :class:`~sea_torchrl.sim.scene.SceneTensors` batch:
:func:`step_agents` applies one action per agent (torch ops, or on a CPU its compiled twin in
``sim/_motion_kernel.py``: the same poses and collisions), :func:`is_navigable` tests world points,
:class:`NavigableSampler` draws start cells.

Examples:
    >>> import math, torch
    >>> nav = torch.ones(1, 40, 40, dtype=torch.bool); nav[0, :, 30:] = False   # blocked from x = 0.75 m
    >>> pose = torch.tensor([[0.5, 0.5, 0.0]])
    >>> new, hit = step_agents(pose, torch.tensor([MOVE_FORWARD]), nav, torch.tensor([0]), 0.025,
    ...                        forward_step=0.25, turn_angle=math.radians(30))
    >>> new, hit
    (tensor([[0.7375, 0.5000, 0.0000]]), tensor([True]))
"""

from __future__ import annotations

import math

import torch

from sea_torchrl.backend import use_kernel
from sea_torchrl.sim.actions import MOVE_FORWARD, NUM_ACTIONS, TURN_LEFT, TURN_RIGHT, substep_count


def wrap_angle(theta: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to ``[-pi, pi)`` radians."""
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


def is_navigable(
    navigable: torch.Tensor, scene_idx: torch.Tensor, xy: torch.Tensor, resolution: float
) -> torch.Tensor:
    """Whether world points are navigable cells of their agent's scene (outside the grid: not navigable).

    Args:
        navigable: (P, H, W) bool.
        scene_idx: (N,) int64, scene of each agent.
        xy: (N, K, 2) float32 world metres.
        resolution: metres per cell.

    Returns:
        (N, K) bool.
    """
    p, h, w = navigable.shape
    col = torch.floor(xy[..., 0] / resolution).long()
    row = torch.floor(xy[..., 1] / resolution).long()
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    flat = scene_idx[:, None] * (h * w) + row.clamp(0, h - 1) * w + col.clamp(0, w - 1)
    return navigable.reshape(-1)[flat] & inside


def step_agents(
    pose: torch.Tensor,
    action: torch.Tensor,
    navigable: torch.Tensor,
    scene_idx: torch.Tensor,
    resolution: float,
    *,
    forward_step: float,
    turn_angle: float,
    backend: str = "auto",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Apply discrete actions with collisions.

    A forward move is checked at sub-steps no longer than half a cell; the agent advances to the last free
    sub-step before the first blocked one (Habitat's navmesh stops the agent at the obstacle too), so it
    never passes through a wall, and ``collision`` is set whenever the full step was not possible.

    Args:
        pose: (N, 3) float32, ``x, y`` metres and ``theta`` radians (CCW from +x).
        action: (N,) int64 in {MOVE_FORWARD, TURN_LEFT, TURN_RIGHT}.
        navigable: (P, H, W) bool, where the agent's centre may stand.
        scene_idx: (N,) int64.
        resolution: metres per cell.
        forward_step: metres per forward move.
        turn_angle: radians per turn.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: torch ops, or on a CPU the compiled loop
            (the same poses and collisions).

    Returns:
        new pose (N, 3) float32 and collision (N,) bool.
    """
    args = (pose, action, navigable, scene_idx, resolution)
    if not use_kernel(backend, pose.device):
        return _step_agents_torch(*args, forward_step=forward_step, turn_angle=turn_angle)
    from sea_torchrl.sim._motion_kernel import step_agents_kernel  # noqa: PLC0415 - numba loads slowly

    return step_agents_kernel(*args, forward_step=forward_step, turn_angle=turn_angle)


def _step_agents_torch(
    pose: torch.Tensor, action: torch.Tensor, navigable: torch.Tensor, scene_idx: torch.Tensor,
    resolution: float, *, forward_step: float, turn_angle: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`step_agents` with torch ops (any device): new pose (N, 3) float32, collision (N,) bool."""
    x, y, theta = pose.unbind(-1)
    cos_theta, sin_theta = torch.cos(theta), torch.sin(theta)
    k = substep_count(forward_step, resolution)
    forward = action == MOVE_FORWARD
    turn = torch.where(action == TURN_LEFT, turn_angle, 0.0) - torch.where(
        action == TURN_RIGHT, turn_angle, 0.0
    )
    frac = torch.arange(1, k + 1, device=pose.device, dtype=pose.dtype) / k
    direction = torch.stack((cos_theta, sin_theta), -1)  # (N, 2)
    path = pose[:, None, :2] + (forward_step * frac)[None, :, None] * direction[:, None, :]  # (N, k, 2)
    free = is_navigable(navigable, scene_idx, path, resolution)
    # Number of leading free sub-steps: cumprod keeps ones until the first blocked sub-step.
    reach = torch.cumprod(free.to(torch.int32), dim=1).sum(1)
    dist = forward_step * reach.to(pose.dtype) / k
    dist = torch.where(forward, dist, 0.0)
    collision = forward & (reach < k)
    new_pose = torch.stack(
        (x + dist * direction[:, 0], y + dist * direction[:, 1], wrap_angle(theta + turn)), -1
    )
    return new_pose, collision


class NavigableSampler:
    """Uniform sampling of start cells among each scene's navigable cells, batched.

    Builds a padded table ``[P, K]`` of navigable flat cell indices once, so that sampling ``N`` starts is
    one gather.

    Args:
        navigable: (P, H, W) bool.

    Examples:
        >>> nav = torch.zeros(2, 4, 4, dtype=torch.bool); nav[0, 1, 2] = True; nav[1, 3, 0] = True
        >>> NavigableSampler(nav).sample(torch.tensor([0, 1]), torch.Generator().manual_seed(0))
        tensor([[1, 2],
                [3, 0]])
    """

    def __init__(self, navigable: torch.Tensor) -> None:
        p, h, w = navigable.shape
        flat = navigable.reshape(p, -1)
        counts = flat.sum(1)
        if (counts == 0).any():
            bad = torch.nonzero(counts == 0).flatten().tolist()
            raise ValueError(f"scenes {bad} have no navigable cell: nowhere to place an agent")
        # Stable sort puts navigable cells first, in row-major order.
        order = torch.sort((~flat).to(torch.uint8), dim=1, stable=True).indices[:, : int(counts.max())]
        self.table = order
        self.counts = counts
        self.width = w

    def sample(self, scene_idx: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Draw one navigable cell per agent.

        Args:
            scene_idx: (N,) int64.
            generator: a CPU ``torch.Generator``.

        Returns:
            (N, 2) int64 ``row, col``.
        """
        u = torch.rand(scene_idx.shape, generator=generator).to(self.counts.device)
        k = torch.floor(u * self.counts[scene_idx]).long().clamp_max(self.counts[scene_idx] - 1)
        flat = self.table[scene_idx, k]
        return torch.stack((flat // self.width, flat % self.width), -1)

    def sample_poses(self, scene_idx: torch.Tensor, generator: torch.Generator,
                     resolution: float) -> torch.Tensor:
        """Draw one start pose per agent: a navigable cell's centre (:meth:`sample`), then a uniform heading.

        Args:
            scene_idx: (N,) int64.
            generator: a CPU ``torch.Generator`` (the cells draw first, then the headings).
            resolution: metres per cell.

        Returns:
            (N, 3) float32 ``x, y`` metres and ``theta`` radians in ``[-pi, pi)``, on the table's device.
        """
        xy = (self.sample(scene_idx, generator).flip(-1).to(torch.float32) + 0.5) * resolution
        theta = (torch.rand(scene_idx.shape, generator=generator) * 2 - 1).to(xy.device) * math.pi
        return torch.cat((xy, theta[:, None]), -1)


__all__ = ["MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "NUM_ACTIONS", "wrap_angle", "is_navigable",
           "step_agents", "NavigableSampler"]
