"""Coverage metrics of semantic maps (SEA IV.A): CovP / CovC and ASCP / ASCC, in m^2.

- :func:`coverage_area`: area of the known (non-void) cells of a map; CovP on the full projected map
  ``M_proj``, CovC on the full completed map ``M_cmplt``.
- :func:`accurate_semantic_coverage`: area of the cells whose class equals the ground truth's, void excluded;
  ASCP on ``M_proj``, ASCC on ``M_cmplt`` (the paper's "intersection between M_proj and M_gt").
- :func:`ground_truth_in_map_frame`: a scene's top-down ground truth resampled (exactly: shifted) into a map's
  frame, so that both metrics compare like with like.

Grids of one resolution align cell for cell only when the map's corner sits on the scene grid's lines, so map
origins are whole cells in scene coordinates: :func:`snap_origin` rounds one, and
:func:`ground_truth_in_map_frame` refuses an origin that is not snapped.

Examples:
    >>> gt = torch.tensor([[[1, 2], [2, 0]]], dtype=torch.uint8)      # wall, floor / floor, void
    >>> proj = torch.tensor([[[1, 3], [0, 5]]], dtype=torch.uint8)    # right, wrong / unknown, wrong
    >>> coverage_area(proj, 0.5), accurate_semantic_coverage(proj, gt, 0.5)
    (tensor([0.7500]), tensor([0.2500]))
"""

from __future__ import annotations

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.mapping._checks import check_resolution
from sea_torchrl.mapping.crops import crop_at
from sea_torchrl.mapping.frame import FusedCells

#: How far (in cells) an origin may sit from the scene grid's lines and still count as snapped: float32
#: round-off of ``k * resolution`` for maps of thousands of cells, far below any real misalignment.
SNAP_TOLERANCE_CELLS = 1e-3


def coverage_area(labels: torch.Tensor, resolution: float) -> torch.Tensor:
    """Area of the known cells (class != 0) of each map: CovP of ``M_proj``, CovC of ``M_cmplt``.

    Args:
        labels: (N, H, W) integer class maps (uint8 by the package's convention), 0 = unknown.
        resolution: metres per cell.

    Returns:
        (N,) float32, m^2.

    Examples:
        >>> coverage_area(torch.tensor([[[0, 1, 2]], [[0, 0, 0]]], dtype=torch.uint8), 0.1)
        tensor([0.0200, 0.0000])
    """
    _check_maps(labels, "labels")
    check_resolution(resolution)
    return area_of(torch.count_nonzero(labels, dim=(-2, -1)), resolution)


def accurate_semantic_coverage(
    labels: torch.Tensor, ground_truth: torch.Tensor, resolution: float
) -> torch.Tensor:
    """Area of the cells whose class equals the ground truth's, void excluded: ASCP / ASCC.

    Args:
        labels: (N, H, W) integer class maps, 0 = unknown.
        ground_truth: (N, H, W) integer classes in the same frame (:func:`ground_truth_in_map_frame`),
            0 = void / exterior; those cells never count.
        resolution: metres per cell.

    Returns:
        (N,) float32, m^2.

    Examples:
        >>> gt = torch.tensor([[[0, 2, 2]]], dtype=torch.uint8)
        >>> accurate_semantic_coverage(torch.tensor([[[0, 2, 1]]], dtype=torch.uint8), gt, 0.1)
        tensor([0.0100])
    """
    _check_maps(labels, "labels")
    _check_maps(ground_truth, "ground_truth")
    if labels.shape != ground_truth.shape:
        raise ValueError(
            f"labels and ground_truth must share one frame and shape; got {tuple(labels.shape)} and "
            f"{tuple(ground_truth.shape)}"
        )
    check_resolution(resolution)
    ground_truth = ground_truth.to(labels.device)
    correct = (labels == ground_truth) & (ground_truth != 0)
    return area_of(torch.count_nonzero(correct, dim=(-2, -1)), resolution)


def coverage_deltas(
    fused: FusedCells,
    ground_truth: torch.Tensor,
    corner: torch.Tensor,
    window: int,
    scratch: torch.Tensor | None = None,
    backend: str = "auto",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Change in known cells and in correctly labelled cells caused by one fusion: incremental CovP / ASCP.

    Counting a 1280 x 1280 map per env at every step reads megabytes per env; a fusion changes only the cells
    it wrote. Those are listed with repeats (:class:`~sea_torchrl.mapping.frame.FusedCells`), so each
    written cell is counted once: the first listing of each cell wins a ``scatter_reduce(amin)`` into a
    window-sized scratch (every written cell lies in its env's window of side ``window``).

    Args:
        fused: what :func:`~sea_torchrl.mapping.fusion.fuse_window` wrote into ``(N, H, W)`` maps.
        ground_truth: (N, H, W) uint8 in the maps' frame.
        corner: (N, 2) int64 map cell of each env's window cell (0, 0).
        window: S, the window side in cells.
        scratch: optional (N * S * S,) int32 work buffer (reused across calls; its content does not matter).
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the torch ops below, or on a CPU the compiled
            loop of ``mapping._metrics_kernel`` (the same counts; it needs the targets in env order, as
            :func:`~sea_torchrl.mapping.fusion.fuse_window` lists them).

    Returns:
        known: (N,) int64, cells that went from unknown (0) to known.
        correct: (N,) int64, change in the number of cells whose label equals a non-void ground truth.

    Examples:
        >>> from sea_torchrl.mapping.frame import FusedCells
        >>> gt = torch.tensor([[[2, 2], [1, 0]]], dtype=torch.uint8)
        >>> u8 = torch.uint8
        >>> fused = FusedCells(target=torch.tensor([0, 0, 2, 3]), before=torch.tensor([0, 0, 1, 0], dtype=u8),
        ...                    after=torch.tensor([2, 2, 5, 7], dtype=u8))
        >>> coverage_deltas(fused, gt, torch.tensor([[0, 0]]), 2)
        (tensor([2]), tensor([0]))
    """
    check_backend(backend)
    n, target = ground_truth.shape[0], fused.target
    if scratch is None or scratch.numel() < n * window * window:
        scratch = torch.empty(n * window * window, dtype=torch.int32, device=target.device)
    if use_kernel(backend, target.device):  # numba loads slowly: its kernels are imported on first use
        from sea_torchrl.mapping._metrics_kernel import coverage_deltas_kernel as body  # noqa: PLC0415
    else:
        body = _coverage_deltas_torch
    return body(fused, ground_truth, corner, window, scratch)


def _coverage_deltas_torch(
    fused: FusedCells, ground_truth: torch.Tensor, corner: torch.Tensor, window: int, scratch: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`coverage_deltas` in torch ops: its arguments, with ``scratch`` given."""
    n, height, width = ground_truth.shape
    target = fused.target
    k = target.numel()
    env = torch.div(target, height * width, rounding_mode="floor")
    local = target - env * (height * width)
    row = torch.div(local, width, rounding_mode="floor")
    col = local - row * width
    corner = corner.to(target.device)
    cell = env * (window * window) + (row - corner[env, 0]) * window + (col - corner[env, 1])
    order = torch.arange(k, dtype=torch.int32, device=target.device)
    scratch.index_fill_(0, cell, k)
    scratch.scatter_reduce_(0, cell, order, reduce="amin")
    first = scratch.take(cell) == order
    truth = ground_truth.reshape(-1).take(target)
    real = truth != 0
    became_known = first & (fused.before == 0) & (fused.after != 0)
    gained = (first & real & (fused.after == truth)).long() - (first & real & (fused.before == truth)).long()
    known = torch.zeros(n, dtype=torch.long, device=target.device).index_add_(0, env, became_known.long())
    correct = torch.zeros(n, dtype=torch.long, device=target.device).index_add_(0, env, gained)
    return known, correct


def snap_origin(origin: torch.Tensor, resolution: float) -> torch.Tensor:
    """Move map origins to the nearest scene-grid corner (whole multiples of ``resolution``).

    Args:
        origin: (..., 2) float, world ``(x, y)`` metres.
        resolution: metres per cell.

    Returns:
        (..., 2) float32, snapped, at most half a cell from ``origin`` per axis.

    Examples:
        >>> snap_origin(torch.tensor([[-0.26, 1.04]]), 0.1)
        tensor([[-0.3000,  1.0000]])
    """
    check_resolution(resolution)
    if origin.shape[-1:] != (2,) or not origin.dtype.is_floating_point:
        raise ValueError(f"origin must be (..., 2) float (x, y); got {tuple(origin.shape)} {origin.dtype}")
    return torch.round(origin.to(torch.float64) / resolution).mul_(resolution).to(torch.float32)


def ground_truth_in_map_frame(
    scene_semantic: torch.Tensor,
    origin: torch.Tensor,
    resolution: float,
    map_size: int,
    sizes: torch.Tensor | None = None,
) -> torch.Tensor:
    """Place each scene's ground-truth grid into its map's frame: map cell ``(r, c)`` gets the class of the
    scene cell under it, void off the scene.

    The scene grid has its corner at world ``(0, 0)`` (:mod:`sea_torchrl.geometry`) and the map's resolution;
    the map's corner is ``origin``, snapped to whole cells (:func:`snap_origin`), so map cell ``(r, c)`` is
    exactly scene cell ``(r + origin_y / res, c + origin_x / res)``: a shift, no resampling.

    Args:
        scene_semantic: (N, Hs, Ws) uint8 ground-truth classes, one scene per env (a padded batch is fine).
        origin: (N, 2) float, world ``(x, y)`` metres of each map's corner, whole multiples of ``resolution``.
        resolution: metres per cell, shared by scenes and maps.
        map_size: F, map side in cells.
        sizes: optional (N, 2) integer, each scene's own ``(Hs, Ws)`` within a padded batch; cells beyond read
            void. Default: the whole grid.

    Returns:
        (N, F, F) of ``scene_semantic``'s dtype.

    Examples:
        >>> scene = torch.arange(1, 7, dtype=torch.uint8).view(1, 2, 3)   # rows y = 0..0.2, cols x = 0..0.3
        >>> ground_truth_in_map_frame(scene, torch.tensor([[0.1, -0.1]]), 0.1, 3)[0]
        tensor([[0, 0, 0],
                [2, 3, 0],
                [5, 6, 0]], dtype=torch.uint8)
    """
    if scene_semantic.ndim != 3:
        raise ValueError(f"scene_semantic must have shape (N, Hs, Ws); got {tuple(scene_semantic.shape)}")
    n = scene_semantic.shape[0]
    if tuple(origin.shape) != (n, 2) or not origin.dtype.is_floating_point:
        raise ValueError(f"origin must be ({n}, 2) float (x, y); got {tuple(origin.shape)} {origin.dtype}")
    check_resolution(resolution)
    if not isinstance(map_size, int) or map_size < 1:
        raise ValueError(f"map_size must be an int >= 1 cells; got {map_size!r}")
    cells = origin.to(torch.float64) / resolution
    whole = torch.round(cells)
    off = float((cells - whole).abs().max())
    if off > SNAP_TOLERANCE_CELLS:
        raise ValueError(
            f"origin must lie on the scene grid (whole multiples of resolution={resolution} m); it is "
            f"{off:.3f} cells off: use snap_origin(origin, resolution)"
        )
    corner = whole.long().flip(-1)  # (N, 2) scene cell (row, col) under map cell (0, 0)
    return crop_at(scene_semantic, corner, (map_size, map_size), limits=sizes)


def area_of(cells: torch.Tensor, resolution: float) -> torch.Tensor:
    """Cell counts to m^2: (...,) integer -> (...,) float32 (scaled in float64: counts reach millions)."""
    return (cells.to(torch.float64) * (resolution * resolution)).to(torch.float32)


def _check_maps(maps: torch.Tensor, name: str) -> None:
    if maps.ndim != 3:
        raise ValueError(f"{name} must have shape (N, H, W); got {tuple(maps.shape)}")
    if maps.dtype.is_floating_point or maps.dtype.is_complex or maps.dtype == torch.bool:
        raise TypeError(f"{name} must hold integer class indices (uint8); got {maps.dtype}")
