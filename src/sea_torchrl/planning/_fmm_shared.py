"""What the eikonal sweeps' two bodies share: the finite infinity of the padded field, and the job handed
to them. :mod:`~sea_torchrl.planning.fmm` (the torch body) and ``planning._fmm_kernel`` (the compiled body)
both import from here; neither imports the other."""

from __future__ import annotations

from typing import NamedTuple

import torch

#: Finite stand-in for infinity inside the sweeps: ``BIG - BIG = 0`` where ``inf - inf`` is NaN, and
#: ``BIG + 1 == BIG`` in float32, so blocked and unreached cells stay exactly ``BIG``.
BIG = 1e30
#: ``BIG * TO_INF`` overflows float32 to ``inf``; a power of two, so distances scale back exactly.
TO_INF = 2.0**30


class SweepJob(NamedTuple):
    """The box of maps that :func:`~sea_torchrl.planning.fmm.fmm_distance` sweeps (``N`` maps of ``H x W``).

    Attributes:
        field: (N, H, W) float32 start field, cells (0 on goal cells, exact or ``inf`` elsewhere); the
            sweeps lower ``field[maps, rows, cols]`` in place to the fixed point.
        free: (N, H, W) bool, traversible cells, goal cells included.
        goal_mask: (N, H, W) bool, goal cells.
        maps: the maps to sweep: ``slice(None)`` (all) or (M,) int64 indices, increasing.
        rows, cols: slices with non-negative bounds, the box the sweeps work in.
        seeds: (len(rows), len(cols)) bool, the box cells of some swept map that may disagree with their
            neighbours at the start.
    """

    field: torch.Tensor
    free: torch.Tensor
    goal_mask: torch.Tensor
    maps: slice | torch.Tensor
    rows: slice
    cols: slice
    seeds: torch.Tensor
