"""Planner distance field: batched :func:`~sea_torchrl.planning.fmm.fmm_distance` vs a loop of scikit-fmm.

``python -c "from sea_torchrl.benchmarks.fmm import run; print(run())"`` prints a markdown table. Every row is
timed in the same call as the scikit-fmm loop it is compared with (the SemExp baseline: one
``skfmm.distance(..., order=1)`` per map, cold, every step), as the best of ``repeats`` interleaved runs, so
that a busy machine slows both sides alike. scikit-fmm is a test and benchmark dependency only.
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Callable

import numpy as np
import torch

from sea_torchrl.planning.fmm import fmm_distance


def indoor_maps(n: int, size: int = 128, goal_distance: float = 40.0,
                seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Indoor-like obstacle maps: walls with doors across the map, furniture boxes, one goal cell.

    Each map has a 1-cell obstacle border, three walls 2 cells thick with one or two doors 6-15 cells wide,
    and ten boxes of 3-14 cells a side; the centre (the agent, in an egocentric local map) is kept free
    and the goal is a cell reachable from it about ``goal_distance`` cells away.

    Args:
        n: number of maps.
        size: map side, cells.
        goal_distance: straight-line distance from the centre to the goal, cells (the nearest reachable
            cell in a random direction).
        seed: numpy RNG seed; one seed gives the same maps.

    Returns:
        traversible (n, size, size) bool and goal_mask (n, size, size) bool with one True cell per map.

    Examples:
        >>> free, goal = indoor_maps(2, size=64, goal_distance=20.0)
        >>> free.shape, goal.flatten(1).sum(1).tolist()
        (torch.Size([2, 64, 64]), [1, 1])
    """
    rng = np.random.default_rng(seed)
    free = np.ones((n, size, size), bool)
    goal = np.zeros((n, size, size), bool)
    rows, cols = np.mgrid[:size, :size]
    centre = size // 2
    for m in free:
        m[[0, -1], :] = m[:, [0, -1]] = False
        for _ in range(3):
            at = rng.integers(size // 6, size - size // 6)
            wall = m[at:at + 2, :] if rng.random() < 0.5 else m[:, at:at + 2].T
            wall[:] = False
            for _ in range(rng.integers(1, 3)):
                start, width = rng.integers(1, size - 16), rng.integers(6, 16)
                wall[:, start:start + width] = True
        for _ in range(10):
            r, c = rng.integers(1, size - 4, 2)
            h, w = rng.integers(3, 15, 2)
            m[r:r + h, c:c + w] = False
        m[(rows - centre) ** 2 + (cols - centre) ** 2 <= 9] = True
    for m, g in zip(free, goal, strict=True):
        reach = _flood(m, centre, centre)
        angle = rng.uniform(0, 2 * np.pi)
        target = centre + goal_distance * np.array([np.sin(angle), np.cos(angle)])
        d2 = np.where(reach, (rows - target[0]) ** 2 + (cols - target[1]) ** 2, np.inf)
        g[np.unravel_index(np.argmin(d2), d2.shape)] = True
    return torch.from_numpy(free), torch.from_numpy(goal)


def _flood(free: np.ndarray, row: int, col: int) -> np.ndarray:
    """(H, W) bool cells 4-connected to ``(row, col)`` through the True cells of (H, W) bool ``free``."""
    reach = np.zeros_like(free)
    reach[row, col] = True
    while True:
        grown = reach.copy()
        grown[1:] |= reach[:-1]
        grown[:-1] |= reach[1:]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if (grown == reach).all():
            return reach
        reach = grown


def add_obstacles(free: torch.Tensor, goal: torch.Tensor, cells: int, maps: int | None = None,
                  seed: int = 0) -> torch.Tensor:
    """A copy of (N, H, W) bool ``free`` with ``cells`` random free non-goal cells blocked in the first
    ``maps`` maps (all when None): the map update between two planner steps."""
    rng = np.random.default_rng(seed)
    out = free.clone()
    for k in range(free.shape[0] if maps is None else maps):
        candidates = torch.nonzero(free[k] & ~goal[k]).numpy()
        for r, c in candidates[rng.choice(len(candidates), cells, replace=False)]:
            out[k, r, c] = False
    return out


def skfmm_distance(free: torch.Tensor, goal: torch.Tensor) -> np.ndarray:
    """(N, H, W) float64 distances from scikit-fmm, one call per map as SemExp makes it, ``inf`` where masked.

    ``phi`` is 1 on free cells and 0 on goal cells, masked elsewhere; ``order=1``; a map without goal is
    all ``inf`` (skfmm refuses a ``phi`` without zero contour).
    """
    import skfmm
    from numpy import ma

    out = np.full(free.shape, np.inf)
    for k, (f, g) in enumerate(zip(free.numpy(), goal.numpy(), strict=True)):
        if g.any():
            phi = ma.masked_array(np.where(g, 0.0, 1.0), ~(f | g))
            out[k] = ma.filled(skfmm.distance(phi, dx=1, order=1), np.inf)
    return out


def _best_ms(fn: Callable[[], object], repeats: int, sync: Callable[[], None]) -> float:
    """Fastest of ``repeats`` runs of ``fn``, milliseconds."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        sync()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def run(device: str = "cpu", n: int = 64, size: int = 128, repeats: int = 5,
        threads: int | None = None, backend: str = "auto") -> str:
    """Markdown table: cold and warm ``fmm_distance`` on ``n`` indoor maps vs a loop of scikit-fmm.

    Rows: a cold solve; warm re-solves (``init`` = the field before the change) after 5 new obstacle cells
    in every map, after 5 in 8 maps, and with no change; scikit-fmm solves each new map cold, as SemExp
    does. The error columns compare with scikit-fmm (``order=1``) on the cells both reach, and count cells
    that one side reaches and the other not. "torch ops" times the same solves with ``backend="torch"``
    (on a CPU, ``backend`` otherwise runs the compiled sweeps of ``sea_torchrl.planning._fmm_kernel``).

    Args:
        device: where ``fmm_distance`` runs ("cpu", "cuda").
        n: maps per batch.
        size: map side, cells.
        repeats: timed runs per row; the fastest is reported.
        threads: torch intra-op threads for the run (restored after); None keeps the current setting.
        backend: ``fmm_distance``'s (:data:`~sea_torchrl.backend.BACKENDS`), timed against the torch ops.

    Examples:
        >>> print(run(n=2, size=32, repeats=1).splitlines()[2])  # doctest: +ELLIPSIS
        | case | fmm_distance ms | ...
    """
    before = torch.get_num_threads()
    torch.set_num_threads(threads or before)
    try:
        return _table(torch.device(device), n, size, repeats, backend)
    finally:
        torch.set_num_threads(before)


def _table(dev: torch.device, n: int, size: int, repeats: int, backend: str) -> str:
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    free, goal = indoor_maps(n, size)
    old = fmm_distance(free.to(dev), goal.to(dev))
    some = min(8, n)
    cases = [
        ("cold solve", free, None),
        ("warm, 5 new obstacle cells in every map", add_obstacles(free, goal, 5), old),
        (f"warm, 5 new obstacle cells in {some} maps", add_obstacles(free, goal, 5, maps=some), old),
        ("warm, map unchanged", free, old),
    ]
    have_skfmm = importlib.util.find_spec("skfmm") is not None
    lines = [
        f"fmm_distance on {n} indoor {size}x{size} maps, goal about 40 cells away, device={dev}, "
        f"backend={backend}, torch threads={torch.get_num_threads()}, fastest of {repeats}"
        + ("" if have_skfmm else "; scikit-fmm is not installed: no comparison"),
        "",
        "| case | fmm_distance ms | torch ops ms | vs torch ops | scikit-fmm loop ms | speed-up | "
        "max rel. error | reach mismatches |",
        "|---|---|---|---|---|---|---|---|",
    ]
    g_dev = goal.to(dev)
    for name, f, init in cases:
        f_dev = f.to(dev)
        ours = fmm_distance(f_dev, g_dev, init=init, backend=backend).cpu().numpy()
        t_ours, t_ops = (
            _best_ms(lambda f_dev=f_dev, init=init, b=b: fmm_distance(f_dev, g_dev, init=init, backend=b),
                     repeats, sync)
            for b in (backend, "torch")
        )
        ours_cells = f"| {name} | {t_ours:.1f} | {t_ops:.1f} | {t_ops / t_ours:.2f}x"
        if not have_skfmm:
            lines.append(f"{ours_cells} | n/a | n/a | n/a | n/a |")
            continue
        ref = skfmm_distance(f, goal)
        t_ref = _best_ms(lambda f=f: skfmm_distance(f, goal), repeats, lambda: None)
        both = np.isfinite(ref) & np.isfinite(ours)
        err = np.max(np.abs(ours[both] - ref[both]) / np.maximum(ref[both], 1.0), initial=0.0)
        mismatches = int((np.isfinite(ref) != np.isfinite(ours)).sum())
        lines.append(f"{ours_cells} | {t_ref:.1f} | {t_ref / t_ours:.2f}x | {err:.1e} | {mismatches} |")
    return "\n".join(lines)
