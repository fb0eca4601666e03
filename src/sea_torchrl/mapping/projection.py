"""Egocentric depth + semantics + pose -> world point cloud -> per-cell class labels (SEA III.B, ``m_proj``).

The pipeline, batched over ``N`` envs with no Python loop over envs or pixels, on any device:

1. :func:`depth_to_camera_points`: a pixel's depth (forward distance) times its ray is a point
   ``(forward, left, up)`` in the camera frame (conventions of :mod:`sea_torchrl.camera`).
2. :func:`camera_to_world`: rotate by the heading, shift by the position, lift by the camera height: world
   ``x, y`` metres and ``z`` metres above the floor.
3. :class:`HeightBands`: ``z`` sorts points into the floor band (explored), the obstacle band (explored and
   obstacle) and the band above, which is dropped (ceilings, wall tops).
4. :func:`project_frame`: bins the kept points of a frame into a window of cells around the agent, aligned
   with the map grid, one label per cell by the top-most rule (SSCNav).
5. :func:`fuse_window`: writes the window into the full maps in place, touching only the observed cells.
6. :func:`local_crop`: the agent-centred ``M x M`` crop of a full map (the policy's ``m_proj``).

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

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from sea_torchrl.backend import check_backend, kernel_threads, use_kernel
from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.geometry import world_to_cell

#: Height levels per band in a point's key: the top-most comparison resolves heights to
#: ``(obstacle_high - obstacle_low) / 256``, 2.5 mm with the default bands, below depth noise (about 1 cm at
#: 2 m for Kinect-class sensors). Points closer than that in one cell tie, and the larger class index wins.
HEIGHT_LEVELS = 256

# A point's key: int16 ``level << 6 | class``, level in [1, 2 * HEIGHT_LEVELS): floor band below
# HEIGHT_LEVELS, obstacle band from it, 0 = no point. Its maximum over a cell is the top-most point, so one
# scatter_reduce(amax) resolves every cell of a batch; int16 halves the window's memory traffic against int32.

#: How far (in cells) a point is pushed along its ray into the surface it hit, so that a point on a grid line
#: (a wall face seen head-on) lands in the surface's cell: 1 % of a cell, below any sensor's noise.
SURFACE_NUDGE_CELLS = 0.01

_CLASS_BITS = 6  # 2**6 = 64 > NUM_CLASSES = 41
_CLASS_MASK = (1 << _CLASS_BITS) - 1
_OBSTACLE_KEY = HEIGHT_LEVELS << _CLASS_BITS  # 16384; the largest key, 511 << 6 | 63 = 32767, fits int16
# Window cells are indexed in float32 on the way (cheaper than int64 arithmetic), exact below 2**24.
_MAX_WINDOW_CELLS = 1 << 24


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


@dataclass(frozen=True)
class FrameProjection:
    """One frame binned into a window of ``S x S`` map cells around each agent (:func:`window_size`), kept as
    the list of the cells it observed.

    Window cell ``(i, j)`` of env ``n`` is map cell ``corner[n] + (i, j)``: the window is aligned with the map
    grid, so fusing it is a shift, not a resampling. A frame observes a few thousand of the window's cells
    (S = 349 for the default camera at 3.75 cm cells, 121801 cells), so the window is stored as the observed
    cells and the packed key of each (height level, then class, of its top-most point): :func:`fuse_window`
    reads nothing else, and the dense ``labels``, ``obstacle``, ``explored`` windows are built when read.

    Attributes:
        cells: (K,) int64, the observed cells as flat window indices ``n * S * S + i * S + j``, each listed
            at least once (a few twice), in env order.
        keys: (K,) int16, the packed key of each listed cell (> 0).
        corner: (N, 2) int64, map cell ``(row, col)`` of window cell ``(0, 0)``; may lie off the map.
        size: S, the window's side in cells.
    """

    cells: torch.Tensor
    keys: torch.Tensor
    corner: torch.Tensor
    size: int

    @property
    def labels(self) -> torch.Tensor:
        """(N, S, S) uint8, class of each cell's top-most point; 0 where no point (or a void one)."""
        return (self._dense_keys() & _CLASS_MASK).to(torch.uint8)

    @property
    def obstacle(self) -> torch.Tensor:
        """(N, S, S) bool, some point of the cell lies in the obstacle band."""
        return self._dense_keys() >= _OBSTACLE_KEY

    @property
    def explored(self) -> torch.Tensor:
        """(N, S, S) bool, the cell holds a kept point (floor or obstacle band)."""
        return self._dense_keys() > 0

    def _dense_keys(self) -> torch.Tensor:
        n = self.corner.shape[0]
        dense = torch.zeros(n * self.size * self.size, dtype=torch.int16, device=self.keys.device)
        dense[self.cells] = self.keys  # a cell listed twice carries one key
        return dense.view(n, self.size, self.size)

    @classmethod
    def from_maps(
        cls, labels: torch.Tensor, obstacle: torch.Tensor, explored: torch.Tensor, corner: torch.Tensor
    ) -> FrameProjection:
        """A window given as dense maps: another projector's output, or a hand-made window.

        Args:
            labels: (N, S, S) uint8 classes in ``[0, 41)``; read only where explored or obstacle.
            obstacle: (N, S, S) bool; implies explored.
            explored: (N, S, S) bool.
            corner: (N, 2) integer map cell of window cell ``(0, 0)``.

        Examples:
            >>> win = torch.tensor([[[0, 3], [2, 0]]], dtype=torch.uint8)
            >>> frame = FrameProjection.from_maps(win, win == 3, win > 0, torch.tensor([[5, 7]]))
            >>> frame.labels.equal(win), frame.obstacle.equal(win == 3), frame.cells.tolist()
            (True, True, [1, 2])
        """
        if labels.ndim != 3 or labels.shape[1] != labels.shape[2] or labels.dtype != torch.uint8:
            raise ValueError(f"labels must be (N, S, S) uint8; got {tuple(labels.shape)} {labels.dtype}")
        for name, mask in (("obstacle", obstacle), ("explored", explored)):
            if mask.shape != labels.shape or mask.dtype != torch.bool:
                raise ValueError(
                    f"{name} must be {tuple(labels.shape)} bool; got {tuple(mask.shape)} {mask.dtype}"
                )
        _check_classes(labels, "labels")
        n, size, _ = labels.shape
        if size * size >= _MAX_WINDOW_CELLS:
            raise ValueError(f"windows must have fewer than {_MAX_WINDOW_CELLS} cells; got {size} x {size}")
        _check_cells(corner, "corner", n)
        cells = (explored | obstacle).reshape(-1).nonzero().squeeze(1)
        # One point per cell: a level of 1 (floor band) or HEIGHT_LEVELS (obstacle band) ranks it.
        level = torch.where(obstacle.reshape(-1)[cells], HEIGHT_LEVELS, 1)
        keys = (level * (1 << _CLASS_BITS) + labels.reshape(-1)[cells]).to(torch.int16)
        return cls(cells=cells, keys=keys, corner=corner.to(torch.int64), size=size)


class FusedCells(NamedTuple):
    """The map cells one :func:`fuse_window` call wrote, with their labels before and after.

    Attributes:
        target: (K,) int64 flat index into the ``(N, H, W)`` maps; a cell may be listed more than once (with
            equal values), and cells of windows crossing the map border are listed at the nearest cell on it.
        before: (K,) uint8 label before the write.
        after: (K,) uint8 label after it.
    """

    target: torch.Tensor
    before: torch.Tensor
    after: torch.Tensor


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
    _check_resolution(resolution)
    size = 2 * _window_half(camera, resolution) + 1
    if size * size >= _MAX_WINDOW_CELLS:
        raise ValueError(
            f"a {size} x {size} window ({camera.max_depth} m range at {resolution} m cells) exceeds "
            f"{_MAX_WINDOW_CELLS} cells; use coarser cells or a shorter camera.max_depth"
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
    _check_depth(depth, camera)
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
    _check_float(pose, "pose", 3)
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
) -> FrameProjection:
    """Bin one egocentric frame per env into map-aligned cells around the agent, one label per cell.

    Points with depth 0 or beyond ``camera.max_depth`` (no return) and points at or above
    ``bands.obstacle_high`` are dropped; the others mark their cell explored, and obstacle in the obstacle
    band (:class:`HeightBands`).

    One label per cell, SSCNav's rule: the class of the top-most (highest ``z``) point wins. It is what a
    top-down map shows, and what top-down ground truth (SMNet) stores: a table top over the floor beneath it,
    a wall over its base, a bed over the rug. A vote would let the many floor points seen under a table's
    edge outvote the table. Each point gets an int16 key, height level then class (:data:`HEIGHT_LEVELS`),
    and one ``scatter_reduce(amax)`` over the batch keeps each cell's top-most point, whatever the order.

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
            :func:`~sea_torchrl.mapping.projection_kernel.project_pixels`, which lists the same cells in the
            same order with the same keys.

    Returns:
        :class:`FrameProjection` with windows of side :func:`window_size` ``(camera, resolution)``.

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
    _check_depth(depth, camera)
    n, _, h, w = depth.shape
    if semantic.ndim == 3:
        semantic = semantic[:, None]
    if tuple(semantic.shape) != (n, 1, h, w):
        shape = tuple(semantic.shape)
        raise ValueError(f"semantic must be ({n}, {h}, {w}) or ({n}, 1, {h}, {w}); got {shape}")
    if semantic.dtype != torch.uint8:
        raise TypeError(f"semantic must be uint8 class indices; got {semantic.dtype}")
    _check_classes(semantic, "semantic")
    _check_float(pose, "pose", 3, n)
    _check_float(origin, "origin", 2, n)
    size = window_size(camera, resolution)
    half = size // 2
    device = depth.device
    left, first_row, level_per_metre, camera_level = _ray_tables(
        dataclasses.astuple(camera), bands.obstacle_low, bands.obstacle_high, device
    )

    pose = pose.to(device=device, dtype=torch.float32)
    offset = pose[:, :2] - origin.to(device=device, dtype=torch.float32)  # (N, 2) x, y metres from the corner
    agent_cell = world_to_cell(offset, resolution)  # (N, 2) row, col
    # Agent position in window cells (col, row), in [half, half + 1) per axis: every point lands in [0, size).
    start = offset / resolution - agent_cell.flip(-1) + half  # (N, 2)
    cos, sin = torch.cos(pose[:, 2:3]), torch.sin(pose[:, 2:3])  # (N, 1)
    # Cells moved per metre of depth along each column's ray: (forward 1, left l) rotated by theta.
    step_col = (cos - sin * left) / resolution  # (N, w)
    step_row = (sin + cos * left) / resolution
    if use_kernel(backend, device):
        from sea_torchrl.mapping.projection_kernel import project_pixels  # noqa: PLC0415 - numba loads slowly

        listed = torch.empty(n * (h - first_row) * w, dtype=torch.int64)
        keys = torch.empty(listed.shape, dtype=torch.int16)
        kernel_threads()
        count = project_pixels(
            depth[:, 0].to(torch.float32).contiguous().numpy(), semantic[:, 0].contiguous().numpy(),
            first_row, level_per_metre.numpy(), np.float32(camera_level), np.float32(camera.max_depth),
            np.float32(SURFACE_NUDGE_CELLS * resolution), start.numpy(), step_col.numpy(), step_row.numpy(),
            size, listed.numpy(), keys.numpy(),
        )
        return FrameProjection(cells=listed[:count], keys=keys[:count], corner=agent_cell - half, size=size)

    depth = depth[:, :, first_row:].to(torch.float32)
    semantic = semantic[:, :, first_row:]
    points = (h - first_row) * w
    level_per_metre = level_per_metre.view(1, 1, -1, 1)
    level = torch.addcmul(torch.full((), camera_level, device=device), depth, level_per_metre)
    keep = (depth > 0).logical_and_(depth <= camera.max_depth)  # False for NaN
    keep.logical_and_(level < 2 * HEIGHT_LEVELS)
    # Floor-band points more than HEIGHT_LEVELS - 1 levels below obstacle_low (0.38 m below the floor by
    # default) share level 1; level 0 is left for "no point".
    key = level.clamp_(min=1.0).to(torch.int16).mul_(1 << _CLASS_BITS).add_(semantic).mul_(keep)
    start = start.view(n, 2, 1, 1, 1)
    step_col, step_row = step_col.view(n, 1, 1, w), step_row.view(n, 1, 1, w)
    # Dropped points are moved to the camera centre, so that their cell index stays a number (fmin maps NaN
    # to one; a product with the mask is much cheaper than torch.where on CPU), then to window cell (0, 0),
    # which no kept point reaches: there their key 0 changes nothing.
    kept = keep.to(torch.float32)  # converted once: products with a bool tensor convert it each time
    # A surface point lies on the border between the cell in front of the surface and the cell of the surface
    # (a wall face seen head-on is exactly on a grid line): push it SURFACE_NUDGE_CELLS further along its ray,
    # so that it lands in the cell it belongs to instead of, by round-off, the free cell before it.
    nudge = torch.full((), SURFACE_NUDGE_CELLS * resolution, device=device)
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
    scratch = torch.empty(n * size * size, dtype=torch.int16, device=device)
    scratch.index_fill_(0, cells, 0)
    scratch.scatter_reduce_(0, flat, key.view(-1), reduce="amax")
    return FrameProjection(cells=cells, keys=scratch.take(cells), corner=agent_cell - half, size=size)


def fuse_window(
    full_labels: torch.Tensor,
    full_obstacle: torch.Tensor,
    full_explored: torch.Tensor,
    frame: FrameProjection,
    backend: str = "auto",
) -> FusedCells:
    """Write one frame's window into the full maps, in place, touching only the cells the frame observed.

    Returns what changed, for incremental metrics: :class:`FusedCells`.

    Per observed cell:

    - labels: a non-void frame label overwrites the stored one (the newest view of a cell is the best
      informed: the agent has usually come closer, and the scene is static); a void label (seen, but class
      unknown to the segmenter) keeps the stored class.
    - explored: accumulates (logical or).
    - obstacle: accumulates (logical or, SemExp's max); a later floor-only view never clears it. A planner
      needs obstacle maps without holes: an obstacle cell can show only floor-band points from some views
      (grazing rays, points rounded across a cell border), and clearing on such a view opens gaps in thin
      walls that the planner then drives into. The scenes are static, so nothing real is lost.

    Window cells off the full map are skipped. Only the frame's listed cells are visited, so the cost scales
    with the observed cells, not with the window or the map.

    Args:
        full_labels: (N, H, W) uint8, contiguous, updated in place.
        full_obstacle: (N, H, W) bool, contiguous, updated in place.
        full_explored: (N, H, W) bool, contiguous, updated in place.
        frame: from :func:`project_frame` on the same map grid (same ``origin`` and ``resolution``).
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the torch ops below, or on a CPU the compiled
            :func:`~sea_torchrl.mapping.projection_kernel.fuse_cells` (the same maps and :class:`FusedCells`;
            it needs ``frame.cells`` in env order, as :class:`FrameProjection` lists them).

    Examples:
        >>> labels = torch.zeros(1, 4, 4, dtype=torch.uint8)
        >>> obstacle = torch.zeros(1, 4, 4, dtype=torch.bool); explored = obstacle.clone()
        >>> win = torch.tensor([[[0, 3], [2, 0]]], dtype=torch.uint8)
        >>> frame = FrameProjection.from_maps(win, win == 3, win > 0, torch.tensor([[3, 1]]))  # row 4 is off
        >>> fused = fuse_window(labels, obstacle, explored, frame)
        >>> labels[0].tolist(), obstacle.nonzero().tolist(), int(explored.sum())
        ([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 3, 0]], [[0, 3, 2]], 1)
    """
    check_backend(backend)
    n, height, width = _check_full_maps(full_labels, full_obstacle, full_explored)
    cells, keys = frame.cells, frame.keys
    if cells.ndim != 1 or keys.shape != cells.shape or (cells.dtype, keys.dtype) != (torch.long, torch.int16):
        raise ValueError(
            "frame.cells and frame.keys must be (K,) int64 and int16; "
            f"got {tuple(cells.shape)} {cells.dtype} and {tuple(keys.shape)} {keys.dtype}"
        )
    _check_cells(frame.corner, "frame.corner", n)
    if cells.device != full_labels.device:
        raise ValueError(f"frame is on {cells.device}, the full maps on {full_labels.device}: use one device")
    if use_kernel(backend, cells.device):
        return _fuse_kernel(full_labels, full_obstacle, full_explored, frame)
    # A cell listed twice gets equal writes, so the result is deterministic without a sort.
    target, key = _fuse_targets(frame, height, width)
    full_explored.view(-1).index_fill_(0, target, True)
    full_obstacle.view(-1).scatter_reduce_(0, target, key >= _OBSTACLE_KEY, reduce="amax")
    label = (key & _CLASS_MASK).to(torch.uint8)
    before = full_labels.take(target)
    after = before * (label == 0) + label  # void keeps the class
    full_labels.put_(target, after)
    return FusedCells(target=target, before=before, after=after)


@functools.lru_cache(maxsize=16)
def _ray_tables(
    camera_fields: tuple, obstacle_low: float, obstacle_high: float, device: torch.device
) -> tuple[torch.Tensor, int, torch.Tensor, float]:
    """What :func:`project_frame` derives from the camera and the bands alone, built once per camera (a
    dozen small ops a frame otherwise): the columns' left slopes (w,) float32, the first image row that can
    keep a point, the height levels per metre of depth of the rows from it (h',) float32, and the camera's
    height level."""
    camera = Camera(*camera_fields)  # keyed by its fields: a mutable dataclass is unhashable
    left, up = pixel_ray_slopes(camera, device=device)
    # Rows whose lowest reachable point (at max_depth) is not below obstacle_high keep nothing (counted on the
    # CPU: no device sync).
    lowest = camera.mount_height + camera.max_depth * pixel_ray_slopes(camera)[1].clamp(max=0.0)
    first_row = int((lowest >= obstacle_high).sum())
    # Height level (float) = (z - obstacle_low) / step + HEIGHT_LEVELS, with z = mount_height + depth * up.
    step = (obstacle_high - obstacle_low) / HEIGHT_LEVELS
    camera_level = (camera.mount_height - obstacle_low) / step + HEIGHT_LEVELS
    return left, first_row, up[first_row:] / step, camera_level


def _fuse_kernel(
    full_labels: torch.Tensor,
    full_obstacle: torch.Tensor,
    full_explored: torch.Tensor,
    frame: FrameProjection,
) -> FusedCells:
    """:func:`fuse_window` by the compiled :func:`~sea_torchrl.mapping.projection_kernel.fuse_cells`."""
    from sea_torchrl.mapping.projection_kernel import fuse_cells  # noqa: PLC0415 - numba loads slowly

    _, height, width = full_labels.shape
    k = frame.cells.numel()
    target = torch.empty(k, dtype=torch.int64)
    before, after = torch.empty(k, dtype=torch.uint8), torch.empty(k, dtype=torch.uint8)
    kernel_threads()
    count = fuse_cells(
        frame.cells.contiguous().numpy(), frame.keys.contiguous().numpy(),
        frame.corner.to(torch.int64).contiguous().numpy(), frame.size, height, width,
        full_labels.view(-1).numpy(), full_obstacle.view(-1).numpy(), full_explored.view(-1).numpy(),
        target.numpy(), before.numpy(), after.numpy(),
    )
    if count < 0:
        raise ValueError("frame.cells must list each env's window cells in env order, as project_frame does")
    return FusedCells(target=target[:count], before=before[:count], after=after[:count])


def _fuse_targets(frame: FrameProjection, height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat full-map cell and key of each of ``frame.cells`` on the map: (K',) int64 and int16."""
    size, corner, cells = frame.size, frame.corner.to(frame.cells.device), frame.cells
    n = corner.shape[0]
    # Env, then window row, by float division: exact, as (index + 0.5) / divisor stays off integers (float64
    # for the batch index, float32 for the window's, which window_size keeps below 2**24).
    env = cells.to(torch.float64).add_(0.5).mul_(1.0 / (size * size)).long()
    local = cells - env * (size * size)
    row = local.to(torch.float32).add_(0.5).mul_(1.0 / size).long()
    env_start = torch.arange(n, device=cells.device) * (height * width)
    bound = torch.tensor([height, width], device=cells.device)
    if bool(((corner >= 0) & (corner + size <= bound)).all()):  # every window on its map: the usual case
        shift = env_start + corner[:, 0] * width + corner[:, 1]  # (N,)
        target = row.mul_(width - size).add_(local).add_(shift.take(env))  # flat corner + (row, col)
        return target, frame.keys
    col = local - row * size + corner.take(env * 2 + 1)
    row += corner.take(env * 2)
    inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
    target = row.mul_(width).add_(col).add_(env_start.take(env))
    return target[inside], frame.keys[inside]


def blind_floor_distance(camera: Camera) -> float:
    """Forward metres to where the lowest image row meets the floor (1.08 m for the default camera).

    Examples:
        >>> round(blind_floor_distance(Camera()), 3)
        1.076
    """
    lowest = (camera.cy - camera.image_height + 0.5) / camera.fy  # up-slope of the bottom row's centre
    return camera.mount_height / -lowest if lowest < 0 else 0.0


def near_floor_cells(
    depth: torch.Tensor,
    pose: torch.Tensor,
    camera: Camera,
    resolution: float,
    origin: torch.Tensor,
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
    _check_depth(depth, camera)
    n = depth.shape[0]
    device = depth.device
    left, bottom, forward = _near_floor_rays(depth, camera, resolution, reach)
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
            :func:`~sea_torchrl.mapping.projection_kernel.mark_floor_samples` (the same cells).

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
    f = full_explored.shape[-1]
    env = torch.arange(depth.shape[0], device=depth.device) if envs is None else envs
    # Samples off the free floor or off the map write the agent's own cell instead (free: it stands there).
    agent = world_to_cell(pose[:, :2] - origin, resolution).clamp(0, f - 1)
    if use_kernel(backend, full_explored.device):
        from sea_torchrl.mapping.projection_kernel import mark_floor_samples  # noqa: PLC0415 - numba loads slowly

        _check_depth(depth, camera)
        left, bottom, forward = _near_floor_rays(depth, camera, resolution, reach)
        pose = pose.to(torch.float32)
        kernel_threads()
        mark_floor_samples(
            bottom.contiguous().numpy(), np.float32(reach), forward.numpy(), left.contiguous().numpy(),
            torch.cos(pose[:, 2]).numpy(), torch.sin(pose[:, 2]).numpy(), pose[:, :2].contiguous().numpy(),
            origin.to(torch.float32).contiguous().numpy(), np.float32(resolution), agent.numpy(),
            env.contiguous().numpy(), full_explored.numpy(),
        )
        return
    cells, valid = near_floor_cells(depth, pose, camera, resolution, origin, reach)
    valid &= ((cells >= 0) & (cells < f)).all(-1)
    # No compaction: invalid samples are written onto the agent's cell.
    cells = torch.where(valid[..., None], cells, agent[:, None, :])
    flat = (env[:, None] * f + cells[..., 0]) * f + cells[..., 1]
    full_explored.view(-1).index_fill_(0, flat.view(-1), True)


def _near_floor_rays(
    depth: torch.Tensor, camera: Camera, resolution: float, reach: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The rays :func:`near_floor_cells` follows: left slope (w',) float32 of each kept column, forward metres
    (N, w') float32 of its lowest pixel (0 = no return), and forward metres (K,) float32 of each sample."""
    left, stride, forward = _near_floor_tables(dataclasses.astuple(camera), resolution, reach, depth.device)
    return left, depth[:, 0, -1, ::stride].to(torch.float32), forward


@functools.lru_cache(maxsize=16)
def _near_floor_tables(
    camera_fields: tuple, resolution: float, reach: float, device: torch.device
) -> tuple[torch.Tensor, int, torch.Tensor]:
    """What :func:`_near_floor_rays` derives from the camera alone, built once per camera: the kept columns'
    left slopes (w',) float32, the column stride, and the samples' forward metres (K,) float32."""
    camera = Camera(*camera_fields)
    # Neighbouring columns' rays lie closer together than a cell over this short range: take every
    # ``stride``-th column so that neighbouring kept rays stay at most a cell apart at ``reach`` (a cell a
    # ray pair straddles is filled from the next pose).
    spacing = reach / camera.fx  # metres between neighbouring columns' rays at the far end
    stride = max(1, int(resolution / spacing))
    left = pixel_ray_slopes(camera, device=device)[0][::stride]
    k = max(1, math.ceil(reach / resolution))
    forward = (torch.arange(k, device=device, dtype=torch.float32) + 0.5) * (reach / k)
    return left, stride, forward


def local_crop(full: torch.Tensor, center_cell: torch.Tensor, size: int) -> torch.Tensor:
    """Agent-centred square crops of full maps (allocentric: map axes, not rotated), 0 off the map.

    Crop cell ``(size // 2, size // 2)`` is ``center_cell``; for an even ``size`` that is the lower-right of
    the four middle cells.

    Args:
        full: (N, H, W) any dtype.
        center_cell: (N, 2) integer map cells ``(row, col)``, may lie off the map.
        size: M, cells, >= 1.

    Returns:
        (N, M, M) of ``full``'s dtype.

    Examples:
        >>> full = torch.arange(1, 10).view(1, 3, 3)
        >>> local_crop(full, torch.tensor([[0, 0]]), 3)[0]
        tensor([[0, 0, 0],
                [0, 1, 2],
                [0, 4, 5]])
    """
    if not isinstance(size, int) or size < 1:
        raise ValueError(f"size must be an int >= 1 cells; got {size!r}")
    _check_cells(center_cell, "center_cell", full.shape[0])
    return crop_at(full, center_cell - size // 2, (size, size))


def crop_at(
    grid: torch.Tensor,
    corner: torch.Tensor,
    size: tuple[int, int],
    limits: torch.Tensor | None = None,
    backend: str = "auto",
) -> torch.Tensor:
    """Crop ``size`` cells of each grid from ``corner`` on, 0 where the crop leaves the grid.

    Args:
        grid: (N, H, W) any dtype.
        corner: (N, 2) integer, grid cell ``(row, col)`` of crop cell ``(0, 0)``; may be negative.
        size: ``(rows, cols)`` of the crop.
        limits: optional (N, 2) integer, each grid's own valid ``(rows, cols)`` when ``grid`` is a padded
            batch; cells beyond read 0. Default: ``(H, W)``.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`; on a CPU, uint8 and bool grids without
            ``limits`` whose crops all lie on the grid are copied row by row by the compiled
            :func:`~sea_torchrl.mapping.projection_kernel.crop_windows`, other calls run the torch ops.

    Returns:
        (N, rows, cols) of ``grid``'s dtype, in one gather.

    Examples:
        >>> crop_at(torch.arange(1, 7).view(1, 2, 3), torch.tensor([[1, 1]]), (2, 3))
        tensor([[[5, 6, 0],
                 [0, 0, 0]]])
    """
    check_backend(backend)
    if grid.ndim != 3:
        raise ValueError(f"grid must have shape (N, H, W); got {tuple(grid.shape)}")
    n, height, width = grid.shape
    _check_cells(corner, "corner", n)
    device = grid.device
    corner = corner.to(device=device, dtype=torch.int64)
    if limits is None and grid.dtype in (torch.uint8, torch.bool) and use_kernel(backend, device):
        from sea_torchrl.mapping.projection_kernel import crop_windows  # noqa: PLC0415 - numba loads slowly

        out = torch.empty((n, *size), dtype=grid.dtype)
        kernel_threads()
        if crop_windows(grid.numpy(), corner.contiguous().numpy(), out.numpy()):
            return out
    bound = torch.tensor([height, width], device=device)
    if limits is not None:
        _check_cells(limits, "limits", n)
        bound = limits.to(device=device, dtype=torch.int64).clamp(max=bound)
    env = torch.arange(n, device=device)
    if bool(((corner >= 0) & (corner + torch.tensor(size, device=device) <= bound)).all()):
        # Every crop inside: index a (copy-free) view of all crop-sized windows by each env's corner, which
        # copies whole crop rows; five times faster on CPU than a gather cell by cell.
        s0, s1, s2 = grid.stride()
        windows = grid.as_strided(
            (n, height - size[0] + 1, width - size[1] + 1, *size), (s0, s1, s2, s1, s2), grid.storage_offset()
        )
        return windows[env, corner[:, 0], corner[:, 1]]
    rows = corner[:, 0:1] + torch.arange(size[0], device=device)  # (N, rows)
    cols = corner[:, 1:2] + torch.arange(size[1], device=device)  # (N, cols)
    bound = bound.expand(n, 2)
    row_in = (rows >= 0) & (rows < bound[:, 0:1])
    col_in = (cols >= 0) & (cols < bound[:, 1:2])
    inside = row_in[:, :, None] & col_in[:, None, :]
    rows, cols = rows.clamp(0, height - 1), cols.clamp(0, width - 1)
    values = grid[env[:, None, None], rows[:, :, None], cols[:, None, :]]
    return torch.where(inside, values, torch.zeros((), dtype=grid.dtype, device=device))


def _window_half(camera: Camera, resolution: float) -> int:
    """Cells from the agent's cell to the window's edge: the farthest point's reach, rounded up, plus one."""
    max_left = (camera.cx - 0.5) / camera.fx  # the outermost column's ray, through its pixel centre
    reach = camera.max_depth * math.hypot(1.0, max_left)
    return math.ceil(reach / resolution) + 1


def _check_classes(classes: torch.Tensor, name: str) -> None:
    if classes.numel() and int(classes.max()) >= NUM_CLASSES:
        raise ValueError(f"{name} classes must lie in [0, {NUM_CLASSES}); got max {int(classes.max())}")


def _check_resolution(resolution: float) -> None:
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a finite number > 0, metres per cell; got {resolution!r}")


def _check_depth(depth: torch.Tensor, camera: Camera) -> None:
    expected = (1, camera.image_height, camera.image_width)
    if depth.ndim != 4 or tuple(depth.shape[1:]) != expected:
        raise ValueError(f"depth must be (N, {', '.join(map(str, expected))}); got {tuple(depth.shape)}")
    if not depth.dtype.is_floating_point:
        raise TypeError(f"depth must be a float tensor of metres; got {depth.dtype}")


def _check_float(tensor: torch.Tensor, name: str, width: int, n: int | None = None) -> None:
    if tensor.ndim != 2 or tensor.shape[1] != width or (n is not None and tensor.shape[0] != n):
        rows = "N" if n is None else n
        raise ValueError(f"{name} must have shape ({rows}, {width}); got {tuple(tensor.shape)}")
    if not tensor.dtype.is_floating_point:
        raise TypeError(f"{name} must be a float tensor; got {tensor.dtype}")


def _check_cells(tensor: torch.Tensor, name: str, n: int) -> None:
    if tuple(tensor.shape) != (n, 2) or tensor.dtype.is_floating_point or tensor.dtype == torch.bool:
        raise ValueError(f"{name} must be ({n}, 2) integer cells; got {tuple(tensor.shape)} {tensor.dtype}")


def _check_full_maps(
    labels: torch.Tensor, obstacle: torch.Tensor, explored: torch.Tensor
) -> tuple[int, int, int]:
    if labels.ndim != 3:
        raise ValueError(f"full_labels must have shape (N, H, W); got {tuple(labels.shape)}")
    for name, tensor, dtype in (
        ("full_labels", labels, torch.uint8),
        ("full_obstacle", obstacle, torch.bool),
        ("full_explored", explored, torch.bool),
    ):
        if tensor.shape != labels.shape or tensor.dtype != dtype:
            raise ValueError(
                f"{name} must be {tuple(labels.shape)} {dtype}; got {tuple(tensor.shape)} {tensor.dtype}"
            )
        if not tensor.is_contiguous():
            raise ValueError(f"{name} must be contiguous: it is updated in place through a flat view")
        if tensor.device != labels.device:
            raise ValueError(f"{name} is on {tensor.device}, full_labels on {labels.device}: use one device")
    return tuple(labels.shape)
