"""Inputs for the bit-identity walk of :data:`sea_torchrl.twins.TWINS` (``tests/test_twins.py``).

``CASES[name](seed)`` returns ``(args, kwargs, outputs)`` for the twin called ``name``: a small random input
drawn from ``seed``, and ``outputs(result, args, kwargs)``, what to compare after the call (the return
value, and for in-place stages the arguments they mutate). Each twin's body is called on its own deep copy
of the input, so in-place stages see identical starting buffers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch


def returned(result: Any, args: tuple, kwargs: dict) -> Any:
    """Compare the return value only (the default for pure stages)."""
    return result


Case = Callable[[int], tuple[tuple, dict, Callable[[Any, tuple, dict], Any]]]

#: twin name -> case builder. Sections per subpackage, as in sea_torchrl/twins.py.
CASES: dict[str, Case] = {}
# --- sim
# --- mapping
# --- planning


def _fmm_sweeps(seed: int):
    """A sweep job of ``fmm_distance``: a warm subset of 17 indoor maps (two chunks of maps at 2 threads),
    random grids swept whole with a sweep cap, or a thin odd-shaped batch with a tolerance."""
    from sea_torchrl.benchmarks.fmm import add_obstacles, indoor_maps  # noqa: PLC0415
    from sea_torchrl.planning.fmm import fmm_distance, sweep_job  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    init, bbox, max_sweeps, tol = None, True, None, 0.0
    if seed % 3 == 0:
        free, goal = indoor_maps(17, size=48, goal_distance=16.0, seed=seed)
        init = fmm_distance(free, goal, backend="torch")
        free = add_obstacles(free, goal, cells=6, maps=9, seed=seed + 1)
    else:
        shape = (9, 21, 17) if seed % 3 == 1 else (9, 5, 23)
        free = torch.rand(shape, generator=g) > 0.3
        goal = torch.zeros(shape, dtype=torch.bool)
        rows, cols = torch.randint(shape[1], (9,), generator=g), torch.randint(shape[2], (9,), generator=g)
        goal[torch.arange(9), rows, cols] = True
        bbox, max_sweeps, tol = (False, 3, 0.0) if seed % 3 == 1 else (True, None, 0.05)
    _, job = sweep_job(free, goal, init, bbox)
    return (job, max_sweeps, tol), {}, lambda result, args, kwargs: args[0].field


def _or_window(seed: int):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(6, 9, 11, generator=g) < 0.3
    offset = torch.randint(-8, 10, (6, 2), generator=g)
    dst = torch.rand(6, 7, 6, generator=g) < 0.2
    return (dst, src, offset), {}, lambda result, args, kwargs: args[0]


def _stamp_new_obstacles(seed: int):
    """Windows inflated by a disk of 2 cells that gain a few raw cells (the scatter), or many (seed 1: the
    torch body's dense pass), some of them fresh (their raw cells replaced)."""
    from sea_torchrl.planning.dilate import dilate_disk, disk_offsets  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    n, size, radius = 6, 40, 2
    raw = torch.rand(n, size, size, generator=g) < 0.02
    now = raw | (torch.rand(n, size, size, generator=g) < (0.002, 0.05, 0.01)[seed % 3])
    fresh = torch.rand(n, generator=g) < 0.3
    now[fresh] = torch.rand(int(fresh.sum()), size, size, generator=g) < 0.03  # raw may lose cells there
    collision = now & (torch.rand(n, size, size, generator=g) < 0.3)
    free = ~dilate_disk(raw, radius)
    args = (now & ~collision, collision, raw, free, fresh, disk_offsets(radius), radius)
    return args, {}, lambda result, args, kwargs: (args[2], args[3])


def _pending_changes(seed: int):
    g = torch.Generator().manual_seed(seed)
    plan_free = torch.rand(6, 40, 40, generator=g) < 0.9
    free = plan_free & (torch.rand(6, 40, 40, generator=g) < 0.99)
    free[2] = plan_free[2]  # a map without pending change
    field = torch.rand(6, 40, 40, generator=g) * 50
    field[torch.rand(6, 40, 40, generator=g) < 0.1] = math.inf
    return (plan_free, free, field), {}, returned


def _lowest_reachable(seed: int):
    """Waypoint searches on random inflated maps, agents near or past the border, escape radius 0, 2 or 3.5
    cells by seed."""
    from sea_torchrl.planning.dilate import dilate_disk  # noqa: PLC0415
    from sea_torchrl.planning.fmm import fmm_distance  # noqa: PLC0415
    from sea_torchrl.planning.waypoints import waypoint_candidates, waypoint_offsets  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    n, m = 32, 40
    obstacle = torch.rand(n, m, m, generator=g) < 0.03
    free = ~dilate_disk(obstacle, 1)
    goal = torch.zeros_like(free)
    goal[torch.arange(n), torch.randint(m, (n,), generator=g), torch.randint(m, (n,), generator=g)] = True
    field = fmm_distance(free, goal, backend="torch")
    pos = torch.rand(n, 2, generator=g) * (m + 6) - 3
    cand, t = waypoint_candidates(pos, waypoint_offsets(4.0))
    return (field, free, obstacle, pos, cand, t, (0.0, 2.0, 3.5)[seed % 3]), {}, returned


CASES["planning.fmm_sweeps"] = _fmm_sweeps
CASES["planning.or_window"] = _or_window
CASES["planning.stamp_new_obstacles"] = _stamp_new_obstacles
CASES["planning.pending_changes"] = _pending_changes
CASES["planning.lowest_reachable"] = _lowest_reachable
