""":func:`~sea_torchrl.mapping.fusion.fuse_window`'s CPU kernel: one pass over a frame's listed cells writes
them into the full maps, as the torch ops write them (same maps, same
:class:`~sea_torchrl.mapping.frame.FusedCells`, bit for bit; ``tests/test_twins.py``).

:func:`fuse_window_kernel` is the kernel twin of the torch body; it takes ``fuse_window``'s checked arguments
and runs the compiled :func:`_fuse_cells` on one bundle of arrays, parallel over envs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.kernel_math import quotient
from sea_torchrl.mapping.evidence import FUSION_MODES, MAX_WEIGHT, VOTE_SHIFT, ViewEvidence
from sea_torchrl.mapping.frame import CLASS_MASK, OBSTACLE_KEY, FrameProjection, FusedCells


class _FuseArrays(NamedTuple):
    """What :func:`_fuse_cells` reads and writes.

    Attributes:
        cells: (K,) int64 listed window cells ``i * S * S + row * S + col``, env by env (env order).
        keys: (K,) int16 their keys.
        corner: (n, 2) int64 map cell of each env's window cell (0, 0).
        size: S, the window side.
        height, width: the maps' H and W.
        labels: (n * H * W,) uint8, obstacle and explored (n * H * W,) bool: the flat maps, updated in place.
        mode: 0 ``last``, 1 ``best_view``, 2 ``votes`` (``evidence.FUSION_MODES`` order).
        quality: (K,) uint8 the listed cells' view quality (empty for ``last``).
        evidence: (n * H * W * C,) uint8 the flat evidence, C bytes per cell, updated in place (empty for
            ``last``); channels: C (0 for ``last``).
        target, before, after: (K,) int64, uint8, uint8 out: the map cells written (window cells off the map
            skipped, order kept) and their labels before and after.
    """

    cells: np.ndarray
    keys: np.ndarray
    corner: np.ndarray
    size: int
    height: int
    width: int
    labels: np.ndarray
    obstacle: np.ndarray
    explored: np.ndarray
    mode: int
    quality: np.ndarray
    evidence: np.ndarray
    channels: int
    target: np.ndarray
    before: np.ndarray
    after: np.ndarray


def fuse_window_kernel(
    full_labels: torch.Tensor, full_obstacle: torch.Tensor, full_explored: torch.Tensor,
    frame: FrameProjection, evidence: ViewEvidence | None,
) -> FusedCells:
    """``fuse_window`` by the compiled loop: its arguments, checked, on a CPU.

    Raises:
        ValueError: ``frame.cells`` are not in env order (nothing is written then).
    """
    _, height, width = full_labels.shape
    k = frame.cells.numel()
    target = torch.empty(k, dtype=torch.int64)
    before, after = torch.empty(k, dtype=torch.uint8), torch.empty(k, dtype=torch.uint8)
    none = torch.empty(0, dtype=torch.uint8)
    mode = 0 if evidence is None else FUSION_MODES.index(evidence.mode)
    quality = none if evidence is None else frame.quality.contiguous()
    data = none if evidence is None else evidence.data
    kernel_threads()
    count = _fuse_cells(_FuseArrays(
        frame.cells.contiguous().numpy(), frame.keys.contiguous().numpy(),
        frame.corner.to(torch.int64).contiguous().numpy(), frame.size, height, width,
        full_labels.view(-1).numpy(), full_obstacle.view(-1).numpy(), full_explored.view(-1).numpy(),
        mode, quality.numpy(), data.view(-1).numpy(), 0 if evidence is None else data.shape[-1],
        target.numpy(), before.numpy(), after.numpy(),
    ))
    if count < 0:
        raise ValueError("frame.cells must list each env's window cells in env order, as project_frame does")
    return FusedCells(target=target[:count], before=before[:count], after=after[:count])


@numba.njit(parallel=True, cache=True, nogil=True)
def _fuse_cells(arrays: _FuseArrays) -> int:  # pragma: no cover - compiled; tested through its twin
    """Write a frame's listed cells into the full maps, as ``fuse_window``'s torch ops do.

    Returns:
        The number of map cells written (the first entries of ``arrays.target``, ``before``, ``after``), or
        -1 if ``arrays.cells`` are not in env order (nothing is written then).
    """
    # One name per field, bound before the parallel loops: numba's parallel loops lose writes to arrays read
    # through a tuple (numba issue 7135), and a tuple assignment of the fields lost them too (tested).
    cells = arrays.cells
    keys = arrays.keys
    corner = arrays.corner
    size = arrays.size
    height = arrays.height
    width = arrays.width
    labels = arrays.labels
    obstacle = arrays.obstacle
    explored = arrays.explored
    mode = arrays.mode
    quality = arrays.quality
    evidence = arrays.evidence
    channels = arrays.channels
    target = arrays.target
    before = arrays.before
    after = arrays.after
    n = corner.shape[0]
    window = size * size
    bounds = np.searchsorted(cells, np.arange(n + 1) * window)  # each env's run of cells
    if bounds[0] != 0 or bounds[n] != cells.shape[0]:
        return -1
    mapped = np.empty(cells.shape[0], np.int64)  # map cell of each listed cell, -1 off the map
    written = np.zeros(n + 1, np.int64)
    misplaced = np.zeros(n, np.bool_)
    for i in numba.prange(n):
        count, bad, row0, col0 = 0, False, corner[i, 0], corner[i, 1]
        for j in range(bounds[i], bounds[i + 1]):  # branch-free
            local = cells[j] - i * window
            bad |= (local < 0) | (local >= window)  # runs found by bisection hold one env only if ordered
            row = quotient(local, size)
            col = col0 + local - row * size
            row += row0
            inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
            mapped[j] = ((i * height + row) * width + col + 1) * inside - 1
            count += inside
        written[i + 1] = count
        misplaced[i] = bad
    if misplaced.any():
        return -1
    for i in range(n):
        written[i + 1] += written[i]
    # The evidence after each listing, written once all are read (empty for last).
    fused = np.empty((written[n] if mode > 0 else 0, max(channels, 1)), np.uint8)
    for i in numba.prange(n):
        # Every value before any write: a cell listed twice reads the same values both times.
        o = written[i]
        for j in range(bounds[i], bounds[i + 1]):
            t = mapped[j]
            if t >= 0:
                label = np.uint8(keys[j] & CLASS_MASK)
                target[o] = t
                before[o] = labels[t]
                if mode == 0:
                    after[o] = before[o] if label == 0 else label  # void keeps the class
                else:
                    e = t * channels
                    fused[o, 0] = evidence[e] + (evidence[e] < 255)  # views, saturating
                    if mode == 1:
                        after[o], fused[o, 1] = _best_view(label, quality[j], before[o], evidence[e + 1])
                    else:
                        after[o], fused[o, 1], fused[o, 2], fused[o, 3] = _votes(
                            label, quality[j], before[o], evidence[e + 1], evidence[e + 2], evidence[e + 3]
                        )
                o += 1
        o = written[i]
        for j in range(bounds[i], bounds[i + 1]):
            t = mapped[j]
            if t >= 0:
                explored[t] = True
                obstacle[t] |= keys[j] >= OBSTACLE_KEY
                labels[t] = after[o]
                if mode > 0:
                    for c in range(channels):
                        evidence[t * channels + c] = fused[o, c]
                o += 1
    return written[n]


@numba.njit(cache=True, inline="always")
def _best_view(label, quality, held_label, held_quality):  # pragma: no cover - compiled
    """``best_view`` of one listing: (label, quality) after; at least as good replaces (ties: the newest)."""
    if label > 0 and quality >= held_quality:
        return label, quality
    return held_label, held_quality


@numba.njit(cache=True, inline="always")
def _votes(label, quality, leader, lead_weight, runner, runner_weight):  # pragma: no cover - compiled
    """``votes`` of one listing: (leader, its weight, runner-up, its weight) after, as uint8; selects, not
    jumps (the listings' classes are unpredictable)."""
    lead, second = np.int32(leader), np.int32(runner)
    lead_w, second_w = np.int32(lead_weight), np.int32(runner_weight)
    vote, weight = np.int32(label), (np.int32(quality) >> VOTE_SHIFT) + 1
    for_leader = (vote > 0) & (vote == lead)
    for_runner = (vote > 0) & ~for_leader & (vote == second)
    other = (vote > 0) & ~for_leader & ~for_runner
    replace = other & (weight >= second_w)
    lead_w = lead_w + weight if for_leader else lead_w
    runner_w = second_w - weight if other else second_w  # a third class wears the runner-up down,
    runner_w = weight if replace else runner_w  # or takes its place
    second_w = second_w + weight if for_runner else runner_w
    second = vote if replace else second
    swap = second_w > lead_w  # strictly: a tie keeps the held label
    lead, second = (second, lead) if swap else (lead, second)
    lead_w, second_w = (second_w, lead_w) if swap else (lead_w, second_w)
    full = np.int32(lead_w > MAX_WEIGHT)
    return np.uint8(lead), np.uint8(lead_w >> full), np.uint8(second), np.uint8(second_w >> full)
