"""The controller's CPU kernels: window updates, obstacle inflation, pending changes and the waypoint search.

:class:`~sea_torchrl.planning.controller.FMMController` runs a dozen small torch ops per step on its
``(N, M, M)`` windows and on its ``(N, K, L)`` waypoint segment samples (about 140 candidate cells times
15 samples per env); on a CPU each op's dispatch and full-size intermediates cost more than the work.
These loops compute the same results, bit for bit, in one pass and stop a segment at its first blocked
sample. They are serial: at these sizes a parallel region's start costs more than it saves.

Each ``*_kernel`` function is the kernel body of a ``planning.*`` pair of :data:`sea_torchrl.twins.TWINS`,
with its torch twin's arguments: :func:`or_window_kernel` (``windows.or_window``),
:func:`stamp_new_obstacles_kernel` (``dilate.stamp_new_obstacles``), :func:`pending_changes_kernel`
(``controller.pending_changes``) and :func:`lowest_reachable_kernel` (``waypoints.short_term_goal``'s
search). Each hands its compiled loop one named bundle of numpy views. Bool grids travel as ``uint8`` 0/1
bytes where the loop ors or ands them: byte ops vectorise.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch


def _bytes(t: torch.Tensor) -> np.ndarray:
    """A bool tensor's numpy view as uint8 0/1 (no copy when contiguous)."""
    return t.contiguous().view(torch.uint8).numpy()


# ------------------------------------------------------------------------------------------------ or_window
class _WindowArrays(NamedTuple):
    src: np.ndarray  # (N, H, W) uint8 0/1
    offset: np.ndarray  # (N, 2) int64 patch corners (row, col) in src
    dst: np.ndarray  # (N, P, Q) uint8 0/1, or-ed in place


def or_window_kernel(dst: torch.Tensor, src: torch.Tensor, offset: torch.Tensor) -> None:
    """``windows.or_window``'s kernel body: ``dst |=`` the on-grid patches of ``src`` at ``offset``."""
    _or_windows(_WindowArrays(_bytes(src), offset.contiguous().numpy(), dst.view(torch.uint8).numpy()))


@numba.njit(cache=True, nogil=True)
def _or_windows(a):
    """``a.dst[n, i, j] |= a.src[n, offset[n, 0] + i, offset[n, 1] + j]`` where that cell is on the grid."""
    src, offset, dst = a.src, a.offset, a.dst
    n, h, w = src.shape
    p, q = dst.shape[1], dst.shape[2]
    for b in range(n):
        r0, c0 = offset[b, 0], offset[b, 1]
        j0, j1 = max(0, -c0), min(q, w - c0)
        for i in range(max(0, -r0), min(p, h - r0)):
            # Row slices, indexed from 0: the loop vectorises (20x faster than indexing with offsets).
            out, row = dst[b, i, j0:j1], src[b, r0 + i, c0 + j0:c0 + j1]
            for j in range(out.shape[0]):
                out[j] = out[j] | row[j]


# -------------------------------------------------------------------------------------- stamp_new_obstacles
class _InflationArrays(NamedTuple):
    obstacle: np.ndarray  # (N, P, P) uint8 0/1
    collision: np.ndarray  # (N, P, P) uint8 0/1
    raw: np.ndarray  # (N, P, P) uint8 0/1, the last inflated obstacle | collision; updated
    free: np.ndarray  # (N, P, P) uint8 0/1, ~dilate(raw); updated
    fresh: np.ndarray  # (N,) bool, maps whose free the caller recomputes
    disk: np.ndarray  # (D, 2) int64 offsets of the inflation disk


def stamp_new_obstacles_kernel(obstacle: torch.Tensor, collision: torch.Tensor, raw: torch.Tensor,
                               free: torch.Tensor, fresh: torch.Tensor, disk: torch.Tensor,
                               radius: int) -> None:
    """``dilate.stamp_new_obstacles``'s kernel body (``radius`` is the disk's: the loop stamps ``disk``)."""
    grids = (t.view(torch.uint8).numpy() for t in (obstacle, collision, raw, free))
    _stamp_new_obstacles(_InflationArrays(*grids, fresh.numpy(), disk.numpy()))


@numba.njit(cache=True, nogil=True)
def _stamp_new_obstacles(a):
    """``a.raw = obstacle | collision``, and on the maps not ``fresh`` clear ``a.free`` in the disk around
    every cell that became raw.

    Outside fresh maps ``raw`` only gains cells (obstacles and collision marks accumulate between
    re-anchorings, which make a map fresh), so a row without a new cell is left as it is.
    """
    obstacle, collision, raw, free, fresh, disk = a.obstacle, a.collision, a.raw, a.free, a.fresh, a.disk
    n, p, q = raw.shape
    one = np.uint8(1)
    for b in range(n):
        for i in range(p):
            ob, co, old = obstacle[b, i], collision[b, i], raw[b, i]
            if fresh[b]:  # the window was re-anchored or cleared: raw may lose cells
                for j in range(q):
                    old[j] = ob[j] | co[j]
                continue
            # A branch-free pass over the row first (it vectorises): most rows gain no raw cell.
            grown = np.uint8(0)
            for j in range(q):
                grown |= (ob[j] | co[j]) & (old[j] ^ one)
            if not grown:
                continue
            for j in range(q):
                if (ob[j] | co[j]) & (old[j] ^ one):
                    old[j] = one
                    for d in range(disk.shape[0]):
                        ii, jj = i + disk[d, 0], j + disk[d, 1]
                        if 0 <= ii < p and 0 <= jj < q:
                            free[b, ii, jj] = 0


# ------------------------------------------------------------------------------------------ pending_changes
class _PendingArrays(NamedTuple):
    plan_free: np.ndarray  # (N, P, P) uint8 0/1, the map the field was solved on
    free: np.ndarray  # (N, P, P) uint8 0/1, the current map
    field: np.ndarray  # (N, P, P) float32
    lowest: np.ndarray  # (N,) float32, written


def pending_changes_kernel(plan_free: torch.Tensor, free: torch.Tensor,
                           field: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``controller.pending_changes``'s kernel body: (N,) bool maps with a pending change, (N,) float32 the
    lowest old value on such cells."""
    lowest = torch.empty(field.shape[0])
    pending = _pending_changes(_PendingArrays(_bytes(plan_free), _bytes(free), field.numpy(), lowest.numpy()))
    return torch.from_numpy(pending), lowest


@numba.njit(cache=True, nogil=True)
def _pending_changes(a):
    """Per map, whether some cell of ``a.plan_free`` is no longer ``a.free`` (a pending change), and into
    ``a.lowest`` the lowest field value on such cells, ``inf`` if none. Returns the (N,) bool flags."""
    plan_free, free, field, lowest = a.plan_free, a.free, a.field, a.lowest
    n, p, q = field.shape
    pending = np.zeros(n, np.bool_)
    one = np.uint8(1)
    for b in range(n):
        lowest[b] = np.inf
        for i in range(p):
            plan, now, values = plan_free[b, i], free[b, i], field[b, i]
            # A byte pass finds the rows with pending cells (it vectorises; a float minimum does not).
            blocked = np.uint8(0)
            for j in range(q):
                blocked |= plan[j] & (now[j] ^ one)
            if not blocked:
                continue
            pending[b] = True
            for j in range(q):
                if plan[j] & (now[j] ^ one) and values[j] < lowest[b]:
                    lowest[b] = values[j]
    return pending


# ----------------------------------------------------------------------------------------- lowest_reachable
class _SegmentArrays(NamedTuple):
    field: np.ndarray  # (N, H, W) float32 distances, cells
    free: np.ndarray  # (N, H, W) bool, the inflated map's free cells
    obstacle: np.ndarray  # (N, H, W) bool, raw obstacles
    pos: np.ndarray  # (N, 2) float32 agent (row, col), cells
    cand: np.ndarray  # (N, K, 2) int64 candidate cells
    t: np.ndarray  # (L,) float32 sample fractions along a segment
    best: np.ndarray  # (N,) int64, written: the chosen candidate's index


def lowest_reachable_kernel(field: torch.Tensor, free: torch.Tensor, obstacle: torch.Tensor,
                            pos: torch.Tensor, cand: torch.Tensor, t: torch.Tensor,
                            escape_radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``waypoints.short_term_goal``'s search, kernel body: best (N,) int64 and its value (N,) float32."""
    best = torch.empty(field.shape[0], dtype=torch.long)
    arrays = _SegmentArrays(field.numpy(), free.numpy(), obstacle.numpy(), pos.numpy(), cand.numpy(),
                            t.numpy(), best.numpy())
    return best, torch.from_numpy(_lowest_reachable(arrays, np.float32(escape_radius * escape_radius)))


@numba.njit(cache=True, nogil=True)
def _lowest_reachable(a, escape2):
    """Per env, the first candidate lowest on ``a.field`` among those the agent reaches in a straight line;
    its index into ``a.best`` (0 when none counts, as ``argmin`` of all ``inf``), and its value returned
    (``inf`` when none counts).

    A candidate counts when it is on the grid and free, and every sample ``pos + t[l] * (centre - pos)`` of
    the segment to its centre is on the grid and free, or within ``sqrt(escape2)`` (float32, cells) of
    ``pos`` and not a raw obstacle. The float32 operations are the torch path's, one rounding each.
    """
    field, free, obstacle, pos, cand, t, best = a.field, a.free, a.obstacle, a.pos, a.cand, a.t, a.best
    n, h, w = field.shape
    inf, half = np.float32(np.inf), np.float32(0.5)
    value = np.full(n, inf, np.float32)
    for b in range(n):
        pr, pc = pos[b, 0], pos[b, 1]
        best[b] = 0
        for k in range(cand.shape[1]):
            cr, cc = cand[b, k, 0], cand[b, k, 1]
            if not (0 <= cr < h and 0 <= cc < w and free[b, cr, cc]) or not field[b, cr, cc] < value[b]:
                continue
            ray_r, ray_c = (np.float32(cr) + half) - pr, (np.float32(cc) + half) - pc
            reached = True
            for s in range(t.shape[0]):
                sr, sc = pr + t[s] * ray_r, pc + t[s] * ray_c
                ir, ic = np.int64(np.floor(sr)), np.int64(np.floor(sc))
                if not (0 <= ir < h and 0 <= ic < w):
                    reached = False
                    break
                if free[b, ir, ic]:
                    continue
                dr, dc = sr - pr, sc - pc
                if not (dr * dr + dc * dc <= escape2) or obstacle[b, ir, ic]:
                    reached = False
                    break
            if reached:
                value[b], best[b] = field[b, cr, cc], k
    return value
