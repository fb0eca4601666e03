"""Which implementation a simulator stage runs: vectorised torch ops, or a compiled CPU kernel.

The renderer (:mod:`sea_torchrl.sim.render_kernel`) and the label noise
(:mod:`sea_torchrl.sim.segmentation_kernel`) each have a numba kernel that computes, on a CPU, exactly
what their torch ops compute, several times faster: the torch ops make several passes over full-size
intermediate tensors, the kernels one. The torch ops are the only path on other devices.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import torch

#: ``torch`` (vectorised ops, any device), ``kernel`` (the compiled CPU loop), or ``auto`` (``kernel`` on
#: a CPU, ``torch`` elsewhere).
BACKENDS: tuple[str, ...] = ("auto", "torch", "kernel")


def check_backend(backend: str) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else a ValueError naming it."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    return backend


def use_kernel(backend: str, device: torch.device) -> bool:
    """Whether ``backend`` runs the compiled kernel for tensors on ``device``.

    Examples:
        >>> use_kernel("auto", torch.device("cpu")), use_kernel("torch", torch.device("cpu"))
        (True, False)
        >>> use_kernel("kernel", torch.device("meta"))
        Traceback (most recent call last):
        ...
        ValueError: backend 'kernel' runs on a CPU only; got tensors on meta
    """
    if check_backend(backend) == "torch":
        return False
    if device.type == "cpu":
        return True
    if backend == "kernel":
        raise ValueError(f"backend 'kernel' runs on a CPU only; got tensors on {device}")
    return False


#: Chunks per thread in :func:`parallel_range`: work is uneven (a column facing a near wall stops early, one
#: down a corridor marches on), so threads take small chunks as they finish. Measured on 2 cores, 64 frames:
#: 2 chunks took 13-28 ms per render (one thread waits for the other), 4 chunks 9-10 ms, one thread 17 ms.
CHUNKS_PER_THREAD = 4


def parallel_range(work: Callable[[int, int], object], total: int, grain: int = 1) -> None:
    """Run ``work(lo, hi)`` over ``[0, total)`` in contiguous chunks on ``torch.get_num_threads()`` threads.

    The kernels are compiled with ``nogil=True``, so the chunks run in parallel: the calling thread and
    ``threads - 1`` pool threads take chunks (:data:`CHUNKS_PER_THREAD` per thread, at least ``grain``
    items each) as they finish. Not numba's own ``parallel=True``: its OpenMP layer keeps a worker spinning
    at 100% of a core even with one thread set (measured), which on a 2-core machine halves whatever runs
    beside it; pool threads block while idle. Chunks write disjoint outputs: the result does not depend on
    the thread count.

    Examples:
        >>> seen = []
        >>> parallel_range(lambda lo, hi: seen.append((lo, hi)), 10)
        >>> sorted(seen)[0][0], sorted(seen)[-1][1], sum(hi - lo for lo, hi in seen)
        (0, 10, 10)
    """
    threads = torch.get_num_threads()
    chunks = min(CHUNKS_PER_THREAD * threads, total // max(grain, 1))
    if threads == 1 or chunks <= 1:
        work(0, total)
        return
    bounds = [total * i // chunks for i in range(chunks + 1)]
    order, lock = iter(range(chunks)), threading.Lock()

    def drain() -> None:
        while True:
            with lock:
                i = next(order, None)
            if i is None:
                return
            work(bounds[i], bounds[i + 1])

    helpers = [_pool(threads - 1).submit(drain) for _ in range(threads - 1)]
    drain()
    for helper in helpers:
        helper.result()  # re-raises a chunk's exception here


_POOL: tuple[int, int, ThreadPoolExecutor] | None = None  # (pid, workers, pool)


def _pool(workers: int) -> ThreadPoolExecutor:
    """A thread pool of at least ``workers`` threads, made again after a fork (threads do not survive it)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid() or _POOL[1] < workers:
        _POOL = (os.getpid(), workers, ThreadPoolExecutor(workers, thread_name_prefix="sea_torchrl-kernel"))
    return _POOL[2]
