"""Egocentric depth + semantics + pose -> world points -> the map cells a frame observes (SEA III.B).

The projection of one frame per env, batched over ``N`` envs with no Python loop over envs or pixels, on any
device:

1. :func:`depth_to_camera_points`: a pixel's depth (forward distance) times its ray is a point
   ``(forward, left, up)`` in the camera frame (conventions of :mod:`sea_torchrl.camera`).
2. :func:`camera_to_world`: rotate by the heading, shift by the position, lift by the camera height: world
   ``x, y`` metres and ``z`` metres above the floor.
3. :class:`HeightBands`: ``z`` sorts points into the floor band (explored), the obstacle band (explored and
   obstacle) and the band above, which is dropped (ceilings, wall tops).
4. :func:`project_frame`: bins the kept points of a frame into a window of :func:`window_size` cells around
   the agent, aligned with the map grid, one label per cell by the top-most rule (SSCNav): a
   :class:`~sea_torchrl.mapping.frame.FrameProjection`, which
   :func:`~sea_torchrl.mapping.fusion.fuse_window` writes into the full maps.

Maps are grids of ``resolution`` metres whose cell ``(0, 0)`` has its corner at the world point ``origin``:
cell ``(row, col)`` covers ``x - origin_x in [col * res, (col + 1) * res)`` and likewise ``y`` for ``row``
(:mod:`sea_torchrl.geometry`, origin subtracted).

Examples:
    >>> from sea_torchrl.camera import Camera
    >>> cam = Camera(image_width=4, image_height=4, hfov_deg=90.0, max_depth=3.0)
    >>> depth = torch.zeros(1, 1, 4, 4); depth[0, 0, 3, 2] = 1.0   # one pixel below the axis, 1 m ahead
    >>> semantic = torch.full((1, 4, 4), 2, dtype=torch.uint8)     # floor
    >>> pose = torch.tensor([[1.02, 1.02, 0.0]])                   # at (1.02, 1.02) m, facing +x
    >>> frame = project_frame(depth, semantic, pose, cam, 0.1, origin=torch.zeros(1, 2))
    >>> (frame.explored[0].nonzero() + frame.corner[0]).tolist()   # map cells (row, col) it saw
    [[7, 20]]
    >>> frame.labels[frame.explored].tolist(), frame.obstacle.any().item()
    ([2], False)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.mapping._checks import check_classes, check_depth, check_float, check_resolution
from sea_torchrl.mapping._rays import frame_rays, window_half
from sea_torchrl.mapping.frame import CLASS_BITS, HEIGHT_LEVELS, MAX_WINDOW_CELLS, FrameProjection
from sea_torchrl.mapping.view_quality import QUALITY_BITS, QUALITY_LEVELS, check_near_range, view_quality


@dataclass
class HeightBands:
    """Which heights above the floor a projected point marks as what (SemExp's height bands).

    A point at height ``z`` (metres above the floor):

    - ``z < obstacle_low``: floor band: marks its cell explored, with its class (floor, door thresholds,
      rugs, low objects the agent rolls over). Points below the floor (noise, steps down) count here.
    - ``obstacle_low <= z < obstacle_high``: obstacle band: marks its cell explored and obstacle.
    - ``z >= obstacle_high``: dropped (ceilings, tops of walls, overhangs the agent passes under).

    Defaults: ``obstacle_low = 0.25`` is SemExp's obstacle floor (``min_z``, 25 cm, in its
    ``Semantic_Mapping``): high enough that floor points with depth noise never read as obstacles, below every
    obstacle class of :mod:`sea_torchrl.categories` (the lowest, toilet, is 0.45 m). ``obstacle_high``
    defaults to the camera height (SemExp: agent height + 1 cm), the agent's own height: nothing above it
    blocks the agent, and keeping ceilings would mark every cell an obstacle. Keep it equal to
    ``Camera.mount_height`` when that changes.

    Not frozen, like :class:`~sea_torchrl.camera.Camera`: hydra refuses overrides on frozen config nodes.

    Args:
        obstacle_low: metres, the floor/obstacle boundary.
        obstacle_high: metres, > ``obstacle_low``, the obstacle/dropped boundary.

    Examples:
        >>> HeightBands()
        HeightBands(obstacle_low=0.25, obstacle_high=0.88)
        >>> HeightBands(obstacle_low=1.0, obstacle_high=0.5)
        Traceback (most recent call last):
        ...
        ValueError: HeightBands needs finite obstacle_low < obstacle_high, metres; got 1.0, 0.5
    """

    obstacle_low: float = 0.25
    obstacle_high: float = Camera.mount_height

    def __post_init__(self) -> None:
        low, high = self.obstacle_low, self.obstacle_high
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(
                f"HeightBands needs finite obstacle_low < obstacle_high, metres; got {low}, {high}"
            )


def window_size(camera: Camera, resolution: float) -> int:
    """Side ``S`` (cells, odd) of a window that holds every point of a frame, the agent's cell in its middle.

    Depth is the *forward* distance, so a point in an image corner at ``max_depth`` lies
    ``max_depth * sqrt(1 + left_slope**2)`` metres from the agent (6.46 m for the default 79 degree camera),
    not ``max_depth``. With ``K`` = that reach in cells, rounded up, plus one for the agent's offset inside
    its cell, ``S = 2 K + 1``.

    Args:
        camera: intrinsics and range.
        resolution: metres per cell, > 0.

    Returns:
        S, cells.

    Examples:
        >>> window_size(Camera(), 0.0375), window_size(Camera(max_depth=1.0), 0.5)
        (349, 9)
    """
    check_resolution(resolution)
    size = 2 * window_half(camera, resolution) + 1
    if size * size >= MAX_WINDOW_CELLS:
        raise ValueError(
            f"a {size} x {size} window ({camera.max_depth} m range at {resolution} m cells) exceeds "
            f"{MAX_WINDOW_CELLS} cells; use coarser cells or a shorter camera.max_depth"
        )
    return size


def depth_to_camera_points(depth: torch.Tensor, camera: Camera) -> torch.Tensor:
    """Back-project depth images into camera-frame points.

    Args:
        depth: (N, 1, h, w) float, metres of forward distance; ``(h, w)`` = the camera's image size.
        camera: intrinsics (:func:`~sea_torchrl.camera.pixel_ray_slopes`).

    Returns:
        (N, h * w, 3) float32, ``(forward, left, up)`` metres, pixels in row-major order. Pixels without a
        return (depth 0) give the camera centre ``(0, 0, 0)``: filtering is the caller's (as in
        :func:`project_frame`).

    Examples:
        >>> cam = Camera(image_width=2, image_height=2, hfov_deg=90.0)
        >>> depth_to_camera_points(torch.full((1, 1, 2, 2), 2.0), cam)[0]
        tensor([[ 2.,  1.,  1.],
                [ 2., -1.,  1.],
                [ 2.,  1., -1.],
                [ 2., -1., -1.]])
    """
    check_depth(depth, camera)
    left, up = pixel_ray_slopes(camera, device=depth.device)
    forward = depth.to(torch.float32)[:, 0]  # (N, h, w)
    points = torch.stack((forward, forward * left, forward * up[:, None]), dim=-1)  # (N, h, w, 3)
    return points.reshape(depth.shape[0], -1, 3)


def camera_to_world(points: torch.Tensor, pose: torch.Tensor, camera: Camera) -> torch.Tensor:
    """Camera-frame points to the world frame.

    The camera sits at the agent's ``(x, y)``, ``camera.mount_height`` above the floor, looking along
    ``theta``, level (no pitch or roll).

    Args:
        points: (N, P, 3) float, ``(forward, left, up)`` metres.
        pose: (N, 3) float, ``(x, y, theta)``: metres, metres, radians CCW from ``+x``.
        camera: gives the mount height.

    Returns:
        (N, P, 3) float32, world ``(x, y, z)`` metres, ``z`` above the floor.

    Examples:
        >>> pts = torch.tensor([[[2.0, 0.5, -0.88]]])        # 2 m ahead, 0.5 m left, on the floor
        >>> camera_to_world(pts, torch.tensor([[1.0, 1.0, math.pi / 2]]), Camera())  # facing +y
        tensor([[[0.5000, 3.0000, 0.0000]]])
    """
    check_float(pose, "pose", 3)
    if points.ndim != 3 or points.shape[-1] != 3 or points.shape[0] != pose.shape[0]:
        raise ValueError(f"points must have shape (N={pose.shape[0]}, P, 3); got {tuple(points.shape)}")
    points = points.to(torch.float32)
    pose = pose.to(device=points.device, dtype=torch.float32)
    cos, sin = torch.cos(pose[:, 2:3]), torch.sin(pose[:, 2:3])  # (N, 1)
    forward, left, up = points.unbind(-1)
    x = pose[:, 0:1] + cos * forward - sin * left
    y = pose[:, 1:2] + sin * forward + cos * left
    return torch.stack((x, y, up + camera.mount_height), dim=-1)


def project_frame(
    depth: torch.Tensor,
    semantic: torch.Tensor,
    pose: torch.Tensor,
    camera: Camera,
    resolution: float,
    origin: torch.Tensor,
    bands: HeightBands | None = None,
    backend: str = "auto",
    near_range: float | None = None,
) -> FrameProjection:
    """Bin one egocentric frame per env into map-aligned cells around the agent, one label per cell.

    Points with depth 0 or beyond ``camera.max_depth`` (no return) and points at or above
    ``bands.obstacle_high`` are dropped; the others mark their cell explored, and obstacle in the obstacle
    band (:class:`HeightBands`).

    One label per cell, SSCNav's rule: the class of the top-most (highest ``z``) point wins. It is what a
    top-down map shows, and what top-down ground truth (SMNet) stores: a table top over the floor beneath it,
    a wall over its base, a bed over the rug. A vote would let the many floor points seen under a table's
    edge outvote the table. Each point gets an int16 key, height level then class
    (:data:`~sea_torchrl.mapping.frame.HEIGHT_LEVELS`), and one ``scatter_reduce(amax)`` over the batch keeps
    each cell's top-most point, whatever the order.

    The geometry is :func:`depth_to_camera_points` then :func:`camera_to_world`, evaluated straight in window
    cells and height levels: each column's ray is rotated once per env, so a pixel costs one multiply-add per
    axis instead of a ``(N, h*w, 3)`` cloud (the tests check both agree). Image rows that cannot reach below
    ``obstacle_high`` within ``max_depth`` (the upper half with the default bands) are skipped.

    Args:
        depth: (N, 1, h, w) float, metres of forward distance, 0 = no return; ``(h, w)`` = the camera's.
        semantic: (N, h, w) or (N, 1, h, w) uint8, class per pixel in ``[0, 41)``.
        pose: (N, 3) float, ``(x, y, theta)`` world metres and radians.
        camera: intrinsics, mount height, range.
        resolution: metres per map cell.
        origin: (N, 2) float, world ``(x, y)`` metres of the map's corner (the corner of its cell ``(0, 0)``).
        bands: height bands; default ``HeightBands()``.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the torch ops below, or on a CPU the compiled
            loop of ``mapping._projection_kernel``, which lists the same cells in the same order with the
            same keys (and qualities).
        near_range: metres, > 0, or None: with a number, each listed cell also carries the view quality
            (:func:`~sea_torchrl.mapping.view_quality.view_quality` of ``depth`` with this ``near_range``)
            of the pixel whose label it keeps: the best quality among the cell's pixels with its top-most
            key. Evidence fusion ranks views by it; None skips the work.

    Returns:
        :class:`~sea_torchrl.mapping.frame.FrameProjection` with windows of side :func:`window_size`
        ``(camera, resolution)``, and ``quality`` (K,) uint8 when ``near_range`` is given (else None).

    Examples:
        >>> cam = Camera(image_width=2, image_height=2, hfov_deg=90.0, max_depth=2.0)
        >>> depth = torch.tensor([[[[1.0, 1.0], [3.0, 1.6]]]])   # up-ward, up-ward, too far, 1.6 m down-ward
        >>> frame = project_frame(depth, torch.full((1, 2, 2), 2, dtype=torch.uint8),
        ...                       torch.tensor([[1.1, 1.1, 0.0]]), cam, 0.25, torch.zeros(1, 2))
        >>> (frame.explored[0].nonzero() + frame.corner[0]).tolist(), frame.obstacle.any().item()
        ([[1, 10]], False)
    """
    bands = HeightBands() if bands is None else bands
    check_backend(backend)
    check_depth(depth, camera)
    n, _, h, w = depth.shape
    if semantic.ndim == 3:
        semantic = semantic[:, None]
    if tuple(semantic.shape) != (n, 1, h, w):
        shape = tuple(semantic.shape)
        raise ValueError(f"semantic must be ({n}, {h}, {w}) or ({n}, 1, {h}, {w}); got {shape}")
    if semantic.dtype != torch.uint8:
        raise TypeError(f"semantic must be uint8 class indices; got {semantic.dtype}")
    check_classes(semantic, "semantic")
    check_float(pose, "pose", 3, n)
    check_float(origin, "origin", 2, n)
    window_size(camera, resolution)  # refuses a window too large to index
    if near_range is not None:
        check_near_range(near_range)
    if use_kernel(backend, depth.device):  # numba loads slowly: its kernels are imported on first use
        from sea_torchrl.mapping._projection_kernel import project_frame_kernel as body  # noqa: PLC0415
    else:
        body = _project_frame_torch
    return body(depth, semantic, pose, camera, resolution, origin, bands, near_range)


def _project_frame_torch(
    depth: torch.Tensor, semantic: torch.Tensor, pose: torch.Tensor, camera: Camera, resolution: float,
    origin: torch.Tensor, bands: HeightBands, near_range: float | None,
) -> FrameProjection:
    """:func:`project_frame` in torch ops: its arguments, checked, with ``semantic`` (N, 1, h, w)."""
    n, _, h, w = depth.shape
    device = depth.device
    rays = frame_rays(pose, camera, resolution, origin, bands.obstacle_low, bands.obstacle_high, device)
    size, first_row = rays.size, rays.first_row
    depth = depth.to(torch.float32)
    quality = None
    if near_range is not None:
        quality = view_quality(depth, camera, near_range)[:, None, first_row:].contiguous()
    depth = depth[:, :, first_row:]
    semantic = semantic[:, :, first_row:]
    points = (h - first_row) * w
    level_per_metre = rays.level_per_metre.view(1, 1, -1, 1)
    level = torch.addcmul(torch.full((), rays.camera_level, device=device), depth, level_per_metre)
    keep = (depth > 0).logical_and_(depth <= camera.max_depth)  # False for NaN
    keep.logical_and_(level < 2 * HEIGHT_LEVELS)
    # Floor-band points more than HEIGHT_LEVELS - 1 levels below obstacle_low (0.38 m below the floor by
    # default) share level 1; level 0 is left for "no point".
    key = level.clamp_(min=1.0).to(torch.int16).mul_(1 << CLASS_BITS).add_(semantic).mul_(keep)
    if quality is not None:
        # Ranked by key << 8 | quality: the maximum is the top-most point, and among the points of its key
        # (the same level and class) the best view.
        key = key.to(torch.int32).mul_(1 << QUALITY_BITS).add_(quality).mul_(keep)
    start = rays.start.view(n, 2, 1, 1, 1)
    step_col, step_row = rays.step_col.view(n, 1, 1, w), rays.step_row.view(n, 1, 1, w)
    # Dropped points are moved to the camera centre, so that their cell index stays a number (fmin maps NaN
    # to one; a product with the mask is much cheaper than torch.where on CPU), then to window cell (0, 0),
    # which no kept point reaches: there their key 0 changes nothing.
    kept = keep.to(torch.float32)  # converted once: products with a bool tensor convert it each time
    # A surface point lies on the border between the cell in front of the surface and the cell of the surface
    # (a wall face seen head-on is exactly on a grid line): push it SURFACE_NUDGE_CELLS further along its ray,
    # so that it lands in the cell it belongs to instead of, by round-off, the free cell before it.
    nudge = torch.full((), rays.nudge, device=device)
    dist = depth.fmin(torch.full((), camera.max_depth, device=device)).add_(nudge).mul_(kept)
    col = torch.addcmul(start[:, 0], dist, step_col).floor_()
    row = torch.addcmul(start[:, 1], dist, step_row).floor_()
    cell = col.add_(row, alpha=size).mul_(kept)  # (N, 1, h', w) float, exact: size**2 < 2**24 (window_size)

    # Fusion needs one point per observed cell: a kept point whose left or upper neighbour pixel lies in the
    # same cell is a repeat (the first point of a cell in raster order never is). Listing only the others
    # costs a compaction, lists a third as many entries as points and halves fuse_window's time (measured in
    # box rooms at 3.75 cm cells).
    single = keep
    single[..., 1:].logical_and_(cell[..., 1:] != cell[..., :-1])
    single[..., 1:, :].logical_and_(cell[..., 1:, :] != cell[..., :-1, :])
    env_start = torch.arange(n, device=device) * (size * size)
    flat = cell.view(n, points).long().add_(env_start[:, None]).view(-1)
    cells = flat.take(single.view(-1).nonzero().squeeze(1))
    # Kept points land in listed cells only (dropped ones in cell (0, 0), never read): clearing those, not
    # the whole scratch window (7.8 M cells at N = 64), is enough for the maximum.
    scratch = torch.empty(n * size * size, dtype=key.dtype, device=device)
    scratch.index_fill_(0, cells, 0)
    scratch.scatter_reduce_(0, flat, key.view(-1), reduce="amax")
    ranks = scratch.take(cells)
    corner = rays.agent_cell - size // 2
    if quality is None:
        return FrameProjection(cells=cells, keys=ranks, corner=corner, size=size)
    keys, quality = (ranks >> QUALITY_BITS).to(torch.int16), (ranks & QUALITY_LEVELS).to(torch.uint8)
    return FrameProjection(cells=cells, keys=keys, corner=corner, size=size, quality=quality)
