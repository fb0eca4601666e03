"""The floor just in front of the camera that no image row sees but that is visibly free (near-floor marks).

The lowest image row meets the floor :func:`blind_floor_distance` ahead (1.08 m for the default camera): the
floor nearer than that is never observed, and a frontier explorer would keep choosing it.
:func:`near_floor_cells` lists the map cells along each column's ray up to that distance or its first
obstacle, and :func:`mark_near_floor` marks them explored in the full maps.

Examples:
    >>> cam = Camera(image_width=2, image_height=2, hfov_deg=90.0, max_depth=3.0)
    >>> explored = torch.zeros(1, 20, 20, dtype=torch.bool)
    >>> depth = torch.zeros(1, 1, 2, 2)         # no return: the floor is free up to the blind distance
    >>> mark_near_floor(explored, depth, torch.tensor([[1.02, 1.02, 0.0]]), cam, 0.1, torch.zeros(1, 2),
    ...                 reach=blind_floor_distance(cam))
    >>> round(blind_floor_distance(cam), 2), int(explored.sum())
    (1.76, 20)
"""

from __future__ import annotations

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.camera import Camera
from sea_torchrl.geometry import world_to_cell
from sea_torchrl.mapping._checks import check_depth
from sea_torchrl.mapping._rays import near_floor_rays


def blind_floor_distance(camera: Camera) -> float:
    """Forward metres to where the lowest image row meets the floor (1.08 m for the default camera).

    Examples:
        >>> round(blind_floor_distance(Camera()), 3)
        1.076
    """
    lowest = (camera.cy - camera.image_height + 0.5) / camera.fy  # up-slope of the bottom row's centre
    return camera.mount_height / -lowest if lowest < 0 else 0.0


def near_floor_cells(
    depth: torch.Tensor, pose: torch.Tensor, camera: Camera, resolution: float, origin: torch.Tensor,
    reach: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Floor cells in front of the camera that no image row sees but that are visibly free.

    The lowest image row meets the floor :func:`blind_floor_distance` ahead (1.08 m for the default
    camera), so the floor nearer than that is never observed, and a frontier explorer would keep choosing it.
    Each column's lowest pixel tells how far its ray runs free over that floor: it hits the floor at the blind
    distance, or the first obstacle in the way sooner (anything lower than that ray is seen by no pixel at
    all). The cells along the column's ray up to there, and at most ``reach`` metres of forward distance,
    are returned: occlusion is respected, nothing behind the first obstacle.

    Args:
        depth: (N, 1, h, w) float, metres of forward distance, 0 = no return.
        pose: (N, 3) float, ``(x, y, theta)``.
        camera: intrinsics and mount height.
        resolution: metres per map cell.
        origin: (N, 2) float, world ``(x, y)`` of the map's corner.
        reach: metres of forward distance to cover (the blind floor distance).

    Returns:
        cells: (N, w' * K, 2) int64 map ``(row, col)``, w' = the columns kept (thinned so that neighbouring
        rays are at most a cell apart), K = samples per column at ``resolution`` spacing;
        valid: (N, w * K) bool, the sample lies before the column's first hit and within ``reach``.

    Examples:
        >>> cam = Camera(image_width=2, image_height=2, hfov_deg=90.0, max_depth=3.0)
        >>> depth = torch.tensor([[[[0.0, 0.0], [0.0, 0.2]]]])  # the right column is blocked 0.2 m ahead
        >>> cells, valid = near_floor_cells(depth, torch.tensor([[1.02, 1.02, 0.0]]), cam, 0.1,
        ...                                 torch.zeros(1, 2), reach=0.3)
        >>> cells[valid].tolist()      # samples 0.05, 0.15, 0.25 m ahead along each column's ray
        [[10, 10], [10, 11], [11, 12], [9, 10], [9, 11]]
    """
    check_depth(depth, camera)
    n = depth.shape[0]
    device = depth.device
    left, bottom, forward = near_floor_rays(depth, camera, resolution, reach)
    k = forward.shape[0]
    free = torch.where(bottom > 0, bottom, torch.full((), reach, device=device)).clamp(max=reach)
    valid = forward.view(1, 1, k) < free[:, :, None]  # (N, w, K)
    pose = pose.to(device=device, dtype=torch.float32)
    cos, sin = torch.cos(pose[:, 2]).view(n, 1, 1), torch.sin(pose[:, 2]).view(n, 1, 1)
    lat = left.view(1, -1, 1) * forward.view(1, 1, k)  # (1, w, K) metres to the left
    x = pose[:, 0].view(n, 1, 1) + forward * cos - lat * sin
    y = pose[:, 1].view(n, 1, 1) + forward * sin + lat * cos
    xy = torch.stack((x, y), -1) - origin.to(device=device, dtype=torch.float32).view(n, 1, 1, 2)
    cells = world_to_cell(xy, resolution).view(n, -1, 2)
    return cells, valid.view(n, -1)


def mark_near_floor(
    full_explored: torch.Tensor,
    depth: torch.Tensor,
    pose: torch.Tensor,
    camera: Camera,
    resolution: float,
    origin: torch.Tensor,
    reach: float,
    envs: torch.Tensor | None = None,
    backend: str = "auto",
) -> None:
    """Mark explored, in place, the free floor of :func:`near_floor_cells` that lies on the maps.

    Args:
        full_explored: (E, F, F) bool, contiguous, the maps updated in place.
        depth, pose, camera, resolution, origin, reach: as :func:`near_floor_cells`, for N envs.
        envs: (N,) int64 distinct maps of ``full_explored`` the envs write, in ``[0, E)``; default ``0..N-1``.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the torch ops below, or on a CPU the compiled
            loop of ``mapping._near_floor_kernel`` (the same cells).

    Examples:
        >>> cam = Camera(image_width=2, image_height=2, hfov_deg=90.0, max_depth=3.0)
        >>> explored = torch.zeros(1, 20, 20, dtype=torch.bool)
        >>> depth = torch.tensor([[[[0.0, 0.0], [0.0, 0.2]]]])
        >>> pose = torch.tensor([[1.02, 1.02, 0.0]])
        >>> mark_near_floor(explored, depth, pose, cam, 0.1, torch.zeros(1, 2), reach=0.3)
        >>> explored[0].nonzero().tolist()   # the samples of near_floor_cells' example
        [[9, 10], [9, 11], [10, 10], [10, 11], [11, 12]]
    """
    check_backend(backend)
    if full_explored.ndim != 3 or full_explored.shape[1] != full_explored.shape[2] or (
        full_explored.dtype != torch.bool or not full_explored.is_contiguous()
    ):
        shape, dtype = tuple(full_explored.shape), full_explored.dtype
        raise ValueError(f"full_explored must be contiguous (E, F, F) bool; got {shape} {dtype}")
    check_depth(depth, camera)
    envs = torch.arange(depth.shape[0], device=depth.device) if envs is None else envs
    if use_kernel(backend, full_explored.device):  # numba loads slowly: its kernels are imported on first use
        from sea_torchrl.mapping._near_floor_kernel import mark_near_floor_kernel as body  # noqa: PLC0415
    else:
        body = _mark_near_floor_torch
    body(full_explored, depth, pose, camera, resolution, origin, reach, envs)


def _mark_near_floor_torch(
    full_explored: torch.Tensor, depth: torch.Tensor, pose: torch.Tensor, camera: Camera, resolution: float,
    origin: torch.Tensor, reach: float, envs: torch.Tensor,
) -> None:
    """:func:`mark_near_floor` in torch ops: its arguments, checked, with ``envs`` given."""
    f = full_explored.shape[-1]
    # Samples off the free floor or off the map write the agent's own cell instead (free: it stands there).
    agent = world_to_cell(pose[:, :2] - origin, resolution).clamp(0, f - 1)
    cells, valid = near_floor_cells(depth, pose, camera, resolution, origin, reach)
    valid &= ((cells >= 0) & (cells < f)).all(-1)
    # No compaction: invalid samples are written onto the agent's cell.
    cells = torch.where(valid[..., None], cells, agent[:, None, :])
    flat = (envs[:, None] * f + cells[..., 0]) * f + cells[..., 1]
    full_explored.view(-1).index_fill_(0, flat.view(-1), True)
