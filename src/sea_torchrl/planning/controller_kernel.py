"""The controller's CPU kernels: map window updates, obstacle inflation and the waypoint search as loops.

:class:`~sea_torchrl.planning.controller.FMMController` runs a dozen small torch ops per step on its
``(N, M, M)`` windows and on its ``(N, K, L)`` waypoint segment samples (about 140 candidate cells times
15 samples per env); on a CPU each op's dispatch and full-size intermediates cost more than the work.
These loops compute the same results, bit for bit, in one pass and stop a segment at its first blocked
sample. They are serial: at these sizes a parallel region's start costs more than it saves.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def or_windows(src, offset, dst):
    """``dst[n, i, j] |= src[n, offset[n, 0] + i, offset[n, 1] + j]`` where that cell is on ``src``'s grid
    (``controller.or_window``'s torch ops).

    Args:
        src: (N, H, W) uint8 0/1 (a bool tensor viewed as bytes: byte ops vectorise).
        offset: (N, 2) int64 patch corners ``(row, col)`` in ``src``.
        dst: (N, P, Q) uint8 0/1, updated in place.
    """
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


@numba.njit(cache=True, nogil=True)
def stamp_new_obstacles(obstacle, collision, raw, free, fresh, disk):
    """``raw = obstacle | collision``, and on the maps not ``fresh`` clear ``free`` in the ``disk`` around
    every cell that became raw (``FMMController._inflate``'s torch ops).

    Outside fresh maps ``raw`` only gains cells (obstacles and collision marks accumulate between
    re-anchorings, which make a map fresh), so a row without a new cell is left as it is.

    Args:
        obstacle, collision: (N, P, P) uint8 0/1 (bool tensors viewed as bytes: byte ops vectorise).
        raw: (N, P, P) uint8 0/1, the last inflated ``obstacle | collision``; updated in place.
        free: (N, P, P) uint8 0/1, ``~dilate(raw)``; updated in place.
        fresh: (N,) bool, maps whose ``free`` the caller recomputes from scratch.
        disk: (D, 2) int64 offsets of the inflation disk.
    """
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


@numba.njit(cache=True, nogil=True)
def pending_changes(plan_free, free, field, lowest):
    """Per map, whether some cell of the field's map ``plan_free`` is no longer ``free`` (a pending change),
    and the lowest field value on such cells, ``inf`` if none (``FMMController._replan``'s torch ops).

    Args:
        plan_free, free: (N, P, P) uint8 0/1.
        field: (N, P, P) float32.
        lowest: (N,) float32, written.

    Returns:
        (N,) bool, maps with a pending change.
    """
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


@numba.njit(cache=True, nogil=True)
def lowest_reachable(field, free, obstacle, pos, cand, t, escape2, best):
    """Per env, the first candidate lowest on ``field`` among those the agent reaches in a straight line
    (``controller.short_term_goal``'s torch ops); its value, ``inf`` when none counts.

    A candidate counts when it is on the grid and free, and every sample ``pos + t[l] * (centre - pos)`` of
    the segment to its centre is on the grid and free, or within ``sqrt(escape2)`` of ``pos`` and not a raw
    obstacle. The float32 operations are the torch path's, one rounding each.

    Args:
        field: (N, H, W) float32 distances, cells.
        free, obstacle: (N, H, W) bool, the inflated map's free cells and the raw obstacles.
        pos: (N, 2) float32 agent ``(row, col)``, cells.
        cand: (N, K, 2) int64 candidate cells.
        t: (L,) float32 sample fractions along a segment (``torch.linspace(0, 1, L)``).
        escape2: float32 squared escape radius, cells^2.
        best: (N,) int64, written: the chosen candidate's index (0 when none counts, as ``argmin`` of all
            ``inf``).

    Returns:
        (N,) float32 the chosen candidates' field values.
    """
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
