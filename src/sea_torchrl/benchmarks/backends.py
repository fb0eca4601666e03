"""Per-stage timing of the torch ops against the CPU kernels, in alternate rounds of one process.

Used by the simulator's and the mapping's stage tables (``bench suite=sim``, ``suite=mapping``): each
stage is a callable taking a backend name; both backends compute the same numbers (tested), so only the
time differs, and alternating them spreads a slow spell of the machine over both alike.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

#: The two implementations compared, in the order they are timed.
BACKENDS = ("torch", "kernel")


def median_ms(stages: dict[str, Callable[[str], object]], repeats: int) -> dict[str, dict[str, float]]:
    """Median milliseconds per call of each stage with each backend.

    Every stage runs once per backend untimed first (numba's first call loads the compiled kernel), then
    ``repeats`` timed rounds, each calling it with ``"torch"`` and then ``"kernel"``.

    Returns:
        ``{stage: {"torch": ms, "kernel": ms}}``.

    Examples:
        >>> ms = median_ms({"noop": lambda backend: None}, repeats=3)
        >>> sorted(ms["noop"]), all(t >= 0 for t in ms["noop"].values())
        (['kernel', 'torch'], True)
    """
    times: dict[str, dict[str, list[float]]] = {name: {b: [] for b in BACKENDS} for name in stages}
    for name, fn in stages.items():
        for backend in BACKENDS:
            fn(backend)
        for _ in range(repeats):
            for backend in BACKENDS:
                begin = time.perf_counter()
                fn(backend)
                times[name][backend].append(time.perf_counter() - begin)
    return {name: {b: statistics.median(t) * 1e3 for b, t in by.items()} for name, by in times.items()}


def table(rows: list[tuple[int, str, dict[str, float]]]) -> str:
    """Markdown table of ``(N, stage, {"torch": ms, "kernel": ms})`` rows, with the ratio.

    Examples:
        >>> print(table([(4, "render", {"torch": 3.0, "kernel": 1.5})]))
        | N | stage | torch ms | kernel ms | torch / kernel |
        |---:|---|---:|---:|---:|
        | 4 | render | 3.00 | 1.50 | 2.0x |
    """
    lines = ["| N | stage | torch ms | kernel ms | torch / kernel |", "|---:|---|---:|---:|---:|"]
    for n, name, ms in rows:
        lines.append(f"| {n} | {name} | {ms['torch']:.2f} | {ms['kernel']:.2f} | "
                     f"{ms['torch'] / ms['kernel']:.1f}x |")
    return "\n".join(lines)
