"""Which implementation a pipeline stage runs: vectorised torch ops, or a compiled CPU kernel.

The simulator's motion, renderer and label noise (:mod:`sea_torchrl.sim.motion_kernel`,
:mod:`~sea_torchrl.sim.render_kernel`, :mod:`~sea_torchrl.sim.segmentation_kernel`, and the bleed bytes'
:mod:`~sea_torchrl.sim.torch_random_kernel`), the mapping (:mod:`sea_torchrl.mapping.projection_kernel`,
:mod:`~sea_torchrl.mapping.metrics_kernel`) and the planner (:mod:`sea_torchrl.planning.fmm_kernel`,
:mod:`~sea_torchrl.planning.controller_kernel`) each have a numba kernel that computes, on a CPU, exactly
what their torch ops compute, several times faster: the torch ops make several passes over full-size
intermediate tensors, or many small dispatches, the kernels one. The torch ops are the only path on
other devices.
"""

from __future__ import annotations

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


def kernel_threads() -> None:
    """Give numba's kernels as many threads as torch has (``torch.set_num_threads`` governs both).

    numba's ``omp`` threading layer loads ``libgomp.so.1``, which is torch's own copy once torch is
    imported: the kernels and torch's ops share one OpenMP pool, so neither oversubscribes the other's
    cores (measured on 2 cores stepping 64 envs: about 4,200 env-steps/s, against 2,400 with numba's
    ``workqueue`` layer or a pool of Python threads, whose threads fight torch's spinning OpenMP workers).
    Starting numba's pool resets that shared pool's size to ``NUMBA_NUM_THREADS``, so torch's count is put
    back.
    """
    import numba  # noqa: PLC0415 - only the kernels need it, and importing it takes a while

    threads = torch.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
