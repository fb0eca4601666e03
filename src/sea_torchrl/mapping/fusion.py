"""Fusion of projected frames into the full maps (N, H, W): labels, obstacle and explored, in place.

:func:`fuse_window` writes a :class:`~sea_torchrl.mapping.frame.FrameProjection` (from
:func:`~sea_torchrl.mapping.projection.project_frame` on the same map grid) into the full maps, visiting only
the cells the frame observed, and returns what it wrote (:class:`~sea_torchrl.mapping.frame.FusedCells`) for
incremental metrics (:func:`~sea_torchrl.mapping.metrics.coverage_deltas`). With
:class:`~sea_torchrl.mapping.evidence.ViewEvidence` it fuses by evidence (the best view, or quality-weighted
votes) instead of letting the newest view win.

Examples:
    >>> from sea_torchrl.mapping.frame import FrameProjection
    >>> labels = torch.zeros(1, 3, 3, dtype=torch.uint8)
    >>> obstacle = torch.zeros(1, 3, 3, dtype=torch.bool); explored = obstacle.clone()
    >>> win = torch.tensor([[[4]]], dtype=torch.uint8)
    >>> fused = fuse_window(labels, obstacle, explored, FrameProjection.from_maps(win, win > 0, win > 0,
    ...                                                                          torch.tensor([[1, 2]])))
    >>> labels[0, 1, 2].item(), obstacle[0, 1, 2].item(), fused.target.tolist()
    (4, True, [5])
"""

from __future__ import annotations

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.mapping._checks import check_cells
from sea_torchrl.mapping.evidence import EVIDENCE_BYTES, MAX_WEIGHT, ViewEvidence, vote_weight
from sea_torchrl.mapping.frame import CLASS_MASK, OBSTACLE_KEY, FrameProjection, FusedCells


def fuse_window(
    full_labels: torch.Tensor,
    full_obstacle: torch.Tensor,
    full_explored: torch.Tensor,
    frame: FrameProjection,
    backend: str = "auto",
    evidence: ViewEvidence | None = None,
) -> FusedCells:
    """Write one frame's window into the full maps, in place, touching only the cells the frame observed.

    Returns what changed, for incremental metrics: :class:`~sea_torchrl.mapping.frame.FusedCells`.

    Per observed cell:

    - labels, without ``evidence`` (``fusion="last"``): a non-void frame label overwrites the stored one;
      a void label (seen, but class unknown to the segmenter) keeps the stored class.
    - labels, with ``evidence`` (:mod:`~sea_torchrl.mapping.evidence`), by ``frame.quality``:
      ``best_view``: a non-void label whose quality is at least the held one's (``evidence.score``)
      replaces the label and its quality; ``votes``: a non-void label adds its
      :func:`~sea_torchrl.mapping.evidence.vote_weight` to its class if that is the held or the runner-up
      one; another class takes the runner-up's place if it weighs at least as much, else lowers the
      runner-up's weight by its own; the runner-up becomes the label when it weighs strictly more; weights
      past 255 halve both. Either way ``evidence.views`` counts the frame (saturating at 255), and a cell
      listed twice in a frame counts once.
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
        frame: from :func:`~sea_torchrl.mapping.projection.project_frame` on the same map grid (same
            ``origin`` and ``resolution``).
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the torch ops below, or on a CPU the compiled
            loop of ``mapping._fusion_kernel`` (the same maps and
            :class:`~sea_torchrl.mapping.frame.FusedCells`; it needs ``frame.cells`` in env order, as
            :func:`~sea_torchrl.mapping.projection.project_frame` lists them).
        evidence: None (``last``), or the :class:`~sea_torchrl.mapping.evidence.ViewEvidence` of the full
            maps, (N, H, W, C) uint8, contiguous, updated in place (its mode from C); it needs
            ``frame.quality`` (``project_frame(..., near_range=...)``).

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
    n, _, _ = _check_full_maps(full_labels, full_obstacle, full_explored)
    cells, keys = frame.cells, frame.keys
    if cells.ndim != 1 or keys.shape != cells.shape or (cells.dtype, keys.dtype) != (torch.long, torch.int16):
        raise ValueError(
            "frame.cells and frame.keys must be (K,) int64 and int16; "
            f"got {tuple(cells.shape)} {cells.dtype} and {tuple(keys.shape)} {keys.dtype}"
        )
    check_cells(frame.corner, "frame.corner", n)
    if cells.device != full_labels.device:
        raise ValueError(f"frame is on {cells.device}, the full maps on {full_labels.device}: use one device")
    if evidence is not None:
        _check_evidence(evidence, full_labels, frame)
    if use_kernel(backend, cells.device):  # numba loads slowly: its kernels are imported on first use
        from sea_torchrl.mapping._fusion_kernel import fuse_window_kernel as body  # noqa: PLC0415
    else:
        body = _fuse_window_torch
    return body(full_labels, full_obstacle, full_explored, frame, evidence)


def _fuse_window_torch(
    full_labels: torch.Tensor, full_obstacle: torch.Tensor, full_explored: torch.Tensor,
    frame: FrameProjection, evidence: ViewEvidence | None,
) -> FusedCells:
    """:func:`fuse_window` in torch ops: its arguments, checked."""
    _, height, width = full_labels.shape
    # A cell listed twice gets equal writes (all read before any write), so the result is deterministic
    # without a sort.
    target, key, quality = _fuse_targets(frame, height, width)
    full_explored.view(-1).index_fill_(0, target, True)
    full_obstacle.view(-1).scatter_reduce_(0, target, key >= OBSTACLE_KEY, reduce="amax")
    label = (key & CLASS_MASK).to(torch.uint8)
    before = full_labels.take(target)
    if evidence is None:
        after = before * (label == 0) + label  # void keeps the class
    else:
        flat = evidence.data.view(-1, evidence.data.shape[-1])
        held = flat.index_select(0, target)  # (K', C) the cells' evidence before
        seen = held[:, 0]
        if evidence.mode == "best_view":
            after, score = _best_view(label, quality, before, held[:, 1])
            rows = (seen + (seen < 255), score)
        else:
            after, *weights = _votes(label, quality, before, held[:, 1], held[:, 2], held[:, 3])
            rows = (seen + (seen < 255), *weights)
        flat.index_copy_(0, target, torch.stack(rows, dim=1))  # views saturate at 255
    full_labels.put_(target, after)
    return FusedCells(target=target, before=before, after=after)


def _best_view(
    label: torch.Tensor, quality: torch.Tensor, before: torch.Tensor, held: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``best_view`` of (K',) listings: their labels and held qualities after, uint8 each."""
    better = (label > 0) & (quality >= held)  # at least as good: ties go to the newest view
    return torch.where(better, label, before), torch.where(better, quality, held)


def _votes(
    label: torch.Tensor, quality: torch.Tensor, leader: torch.Tensor, lead_weight: torch.Tensor,
    runner: torch.Tensor, runner_weight: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``votes`` of (K',) listings: leader, its weight, runner-up, its weight after, uint8 each."""
    leader, lead_weight, runner, runner_weight = (
        t.to(torch.int32) for t in (leader, lead_weight, runner, runner_weight)
    )
    vote, weight = label.to(torch.int32), vote_weight(quality)
    for_leader = (vote > 0) & (vote == leader)
    for_runner = (vote > 0) & ~for_leader & (vote == runner)
    other = (vote > 0) & ~for_leader & ~for_runner
    replace = other & (weight >= runner_weight)
    lead_weight = lead_weight + weight * for_leader
    runner_weight = torch.where(
        for_runner, runner_weight + weight,
        torch.where(replace, weight, torch.where(other, runner_weight - weight, runner_weight)),
    )
    runner = torch.where(replace, vote, runner)
    swap = runner_weight > lead_weight  # strictly: a tie keeps the held label
    leader, runner = torch.where(swap, runner, leader), torch.where(swap, leader, runner)
    lead_weight, runner_weight = (torch.where(swap, runner_weight, lead_weight),
                                  torch.where(swap, lead_weight, runner_weight))
    full = (lead_weight > MAX_WEIGHT).to(torch.int32)
    return tuple(t.to(torch.uint8) for t in (leader, lead_weight >> full, runner, runner_weight >> full))


def _fuse_targets(
    frame: FrameProjection, height: int, width: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Flat full-map cell, key and quality (None without) of each of ``frame.cells`` on the map: (K',) int64,
    int16 and uint8."""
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
        return target, frame.keys, frame.quality
    col = local - row * size + corner.take(env * 2 + 1)
    row += corner.take(env * 2)
    inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
    target = row.mul_(width).add_(col).add_(env_start.take(env))
    return target[inside], frame.keys[inside], None if frame.quality is None else frame.quality[inside]


def _check_evidence(evidence: ViewEvidence, labels: torch.Tensor, frame: FrameProjection) -> None:
    data = getattr(evidence, "data", None)
    shapes = [(*labels.shape, c) for c in EVIDENCE_BYTES.values()]
    if not (isinstance(evidence, ViewEvidence) and isinstance(data, torch.Tensor)
            and tuple(data.shape) in shapes and data.dtype == torch.uint8 and data.is_contiguous()
            and data.device == labels.device):
        raise ValueError(
            f"evidence.data must be contiguous uint8 of shape {' or '.join(map(str, shapes))} on "
            f"{labels.device}, as full_labels; got {_describe(data)}"
        )
    quality = frame.quality
    if quality is None or quality.shape != frame.cells.shape or quality.dtype != torch.uint8:
        raise ValueError(
            "evidence fusion ranks views by frame.quality, (K,) uint8: project the frame with near_range; "
            f"got {None if quality is None else (tuple(quality.shape), quality.dtype)}"
        )


def _describe(value: object) -> str:
    if isinstance(value, torch.Tensor):
        return f"{tuple(value.shape)} {value.dtype} on {value.device}"
    return type(value).__name__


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
