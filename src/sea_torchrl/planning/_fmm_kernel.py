"""The eikonal sweeps' CPU kernel: the schedule of :mod:`~sea_torchrl.planning.fmm`'s torch sweeps, compiled.

:func:`sweep_box_kernel` is the kernel body of :func:`~sea_torchrl.planning.fmm.fmm_distance`'s sweeps
(the ``planning.fmm_sweeps`` twin of :mod:`sea_torchrl.twins`): handed the same ``SweepJob`` as the torch
body, it lowers the same box of the same field, bit for bit, in one compiled call (pad, sweep, write
back). It follows the torch body's schedule and rounding:

- the same sweeps: diagonals of one family walked both ways at once, each direction starting at the first
  diagonal holding a dirty cell, families alternating, stopping when a sweep lowers nothing (or after
  ``max_sweeps``); one schedule shared by all maps, as the torch path shares it;
- the same update, ``min(a, b) + (d + sqrt(2 - d^2)) / 2`` with ``d = min(|a - b|, 1)``, rounded as
  torch's CPU ops round it: ``addcmul`` is a fused multiply-add there
  (:func:`~sea_torchrl.kernel_math.fma32`) and ``rsqrt(e)`` is ``1 / sqrt(e)``;
- the same reads: a step's two diagonals are computed from the field as it was before the step, then
  written, as one torch op computes its whole (2, length, N) view before storing it;
- the same changed-cell marks: a cell visited twice in a sweep keeps the mark of its last visit, as torch's
  ``lt(..., out=)`` overwrites it.

The maps are split into chunks of whole maps, one per thread (numba's OpenMP threads, which are torch's:
:func:`~sea_torchrl.backend.kernel_threads`); within a sweep the maps are independent, so the chunks
change nothing, and their changed marks are merged between sweeps. The loop over a chunk's maps is
innermost and contiguous, so it vectorises.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.kernel_math import fma32
from sea_torchrl.planning._fmm_shared import BIG, SweepJob

#: The padded field's finite infinity (a float32 global: numba freezes it as a constant).
_BIG = np.float32(BIG)


class _SweepArrays(NamedTuple):
    """The arrays of one :func:`_solve_box` call (numpy views of the job's tensors)."""

    field: np.ndarray  # (N, H, W) float32 start field, inf where unreached; the box of `maps` solved in place
    free: np.ndarray  # (N, H, W) bool traversible cells, goal cells included
    goal: np.ndarray  # (N, H, W) bool goal cells
    maps: np.ndarray  # (M,) int64 the maps to solve, in order
    seeds: np.ndarray  # (r1 - r0, c1 - c0) bool cells that may disagree with their neighbours at the start


class _Box(NamedTuple):
    """The half-open box of rows ``[r0, r1)`` and columns ``[c0, c1)`` that the sweeps work in."""

    r0: int
    r1: int
    c0: int
    c1: int


def sweep_box_kernel(job: SweepJob, max_sweeps: int | None, tol: float) -> None:
    """:func:`~sea_torchrl.planning.fmm.fmm_distance`'s sweeps as one compiled call: ``job.field`` lowered
    in place (the torch body's arguments: the job, the sweep cap (None: none), the tolerance in cells)."""
    kernel_threads()
    n, h, w = job.field.shape
    index = torch.arange(n) if isinstance(job.maps, slice) else job.maps
    box = _Box(*job.rows.indices(h)[:2], *job.cols.indices(w)[:2])  # the slices' bounds, clipped to the maps
    arrays = _SweepArrays(job.field.numpy(), job.free.numpy(), job.goal_mask.numpy(), index.numpy(),
                          job.seeds.numpy())
    chunks = max(1, min(torch.get_num_threads(), len(index) // 8))  # chunks of >= 8 maps
    _solve_box(arrays, box, -1 if max_sweeps is None else max_sweeps, tol, chunks)


@numba.njit(cache=True, nogil=True, inline="always")
def _diagonal(fam: int, k: int, h: int, w: int) -> tuple[int, int, int, int]:
    """Padded ``(row, col)`` of the top cell of diagonal ``k`` of ``fam`` (as the torch sweeper's), its
    length, and the column step from one cell to the next one down (family 0 runs down-left)."""
    if fam == 0:
        r0, r1 = max(1, k - w), min(h, k - 1)
        return r0, k - r0, r1 - r0 + 1, -1
    j = k - h - 1
    r0, r1 = max(1, 1 - j), min(h, w - j)
    return r0, r0 + j, r1 - r0 + 1, 1


@numba.njit(cache=True, nogil=True, inline="always")
def _min(a, b):
    """``torch.minimum`` of two numbers that are not NaN (a select, which vectorises)."""
    return a if a < b else b


# error_model="numpy": no ZeroDivisionError check on the division, whose branch stops vectorisation.
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _relax(u, pen, fam, k, h, w, m0, m1, out):
    """The upwind values of diagonal ``k`` of ``fam`` for maps ``[m0, m1)``, into ``out[:length]``."""
    r0, c0, length, dc = _diagonal(fam, k, h, w)
    one, two, half = np.float32(1.0), np.float32(2.0), np.float32(0.5)
    for i in range(length):
        r, c = r0 + i, c0 + dc * i
        # Contiguous rows of maps: the loop below vectorises over them.
        left, right, up, down = u[r, c - 1, m0:m1], u[r, c + 1, m0:m1], u[r - 1, c, m0:m1], u[r + 1, c, m0:m1]
        p, o = pen[r, c, m0:m1], out[i]
        for m in range(m1 - m0):
            a, b = _min(left[m], right[m]), _min(up[m], down[m])
            d = _min(abs(a - b), one)
            e = fma32(-d, d, two)  # torch: addcmul(2, d, d, value=-1)
            d = fma32(e, one / np.sqrt(e), d)  # torch: d.addcmul_(e, rsqrt(e)), rsqrt = 1 / sqrt
            o[m] = (_min(a, b) + p[m]) + half * d


@numba.njit(cache=True, nogil=True)
def _commit(u, fam, k, h, w, m0, m1, new, tol, changed):
    """Store ``new`` (from :func:`_relax`) where it lowers the field; mark a cell changed when it lowers
    some map's value by more than ``tol``, unmark it otherwise (the mark of the last visit stands)."""
    r0, c0, length, dc = _diagonal(fam, k, h, w)
    for i in range(length):
        r, c = r0 + i, c0 + dc * i
        cur, value = u[r, c, m0:m1], new[i]
        lowered = False
        for m in range(m1 - m0):
            lowered |= (value[m] + tol if tol > 0 else value[m]) < cur[m]
            cur[m] = _min(cur[m], value[m])
        changed[r - 1, c - 1] = lowered


@numba.njit(cache=True, nogil=True)
def _solve_box(a, box, max_sweeps, tol, chunks):
    """The torch sweeps' whole job on a box of some maps: pad, sweep, write back.

    Args:
        a: :class:`_SweepArrays`; the box of ``a.maps`` in ``a.field`` is lowered in place.
        box: :class:`_Box`.
        max_sweeps, tol, chunks: as :func:`sweep_to_fixed_point`.
    """
    field, free, goal, maps = a.field, a.free, a.goal, a.maps
    r0, c0 = box.r0, box.c0
    h, w, m = box.r1 - r0, box.c1 - c0, maps.shape[0]
    u = np.full((h + 2, w + 2, m), _BIG, np.float32)
    pen = np.full((h + 2, w + 2, m), _BIG, np.float32)
    zero = np.float32(0.0)
    for r in range(h):
        for c in range(w):
            for b in range(m):
                k, i, j = maps[b], r0 + r, c0 + c
                u[r + 1, c + 1, b] = min(field[k, i, j], _BIG)
                pen[r + 1, c + 1, b] = _BIG if goal[k, i, j] or not free[k, i, j] else zero
    sweep_to_fixed_point(u, pen, a.seeds, max_sweeps, tol, chunks)
    inf = np.float32(np.inf)
    for b in range(m):
        k = maps[b]
        for r in range(h):
            for c in range(w):
                value = u[r + 1, c + 1, b]
                field[k, r0 + r, c0 + c] = inf if value >= _BIG else value


@numba.njit(cache=True, nogil=True, parallel=True)
def sweep_to_fixed_point(u, pen, seeds, max_sweeps, tol, chunks):
    """Sweep a padded field in place until no sweep lowers it, as the torch sweeper's ``solve`` does.

    Args:
        u: (H + 2, W + 2, N) float32 C-contiguous field, padded by one ``_BIG`` cell; lowered in place.
        pen: (H + 2, W + 2, N) float32, 0 where the update applies, ``_BIG`` on goal and blocked cells.
        seeds: (H, W) bool, the cells that may disagree with their neighbours at the start.
        max_sweeps: cap on sweeps; negative for none.
        tol: float32 cells; a cell lowered by at most this is not marked changed.
        chunks: number of map chunks run in parallel (1 .. N).
    """
    h, w, n = u.shape[0] - 2, u.shape[1] - 2, u.shape[2]
    top = h + w
    tol = np.float32(tol)
    bounds = np.linspace(0, n, chunks + 1).astype(np.int64)
    width = int(np.max(bounds[1:] - bounds[:-1]))
    scratch = np.empty((chunks, 2, min(h, w), width), np.float32)
    changed = np.zeros((chunks, h, w), np.bool_)
    dirty = seeds.copy()
    fam, count = 0, 0
    while max_sweeps < 0 or count < max_sweeps:
        first_up, first_down = top + 1, -1
        for r in range(h):
            for c in range(w):
                if dirty[r, c]:
                    k = r + c + 2 if fam == 0 else c - r + h + 1
                    first_up, first_down = min(first_up, k), max(first_down, k)
        if first_down < 0:
            break
        start = min(first_up, top + 2 - first_down)
        for t in numba.prange(chunks):
            m0, m1 = bounds[t], bounds[t + 1]
            marks = changed[t]
            marks[:] = False
            for k_up in range(start, top + 1):
                k_down = top + 2 - k_up
                up = k_up >= first_up
                down = k_down <= first_down and not (up and k_down == k_up)
                if up:
                    _relax(u, pen, fam, k_up, h, w, m0, m1, scratch[t, 0])
                if down:
                    _relax(u, pen, fam, k_down, h, w, m0, m1, scratch[t, 1])
                if up:
                    _commit(u, fam, k_up, h, w, m0, m1, scratch[t, 0], tol, marks)
                if down:
                    _commit(u, fam, k_down, h, w, m0, m1, scratch[t, 1], tol, marks)
        # Cells next to a lowered cell (of any map) may change in the next sweep.
        dirty[:] = False
        for r in range(h):
            for c in range(w):
                lowered = False
                for t in range(chunks):
                    lowered |= changed[t, r, c]
                if lowered:
                    dirty[r, c] = True
                    if r > 0:
                        dirty[r - 1, c] = True
                    if r < h - 1:
                        dirty[r + 1, c] = True
                    if c > 0:
                        dirty[r, c - 1] = True
                    if c < w - 1:
                        dirty[r, c + 1] = True
        fam, count = 1 - fam, count + 1
