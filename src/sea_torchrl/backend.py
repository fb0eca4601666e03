"""Which implementation a pipeline stage runs: vectorised torch ops, or a compiled CPU kernel.

Every hot stage of the simulator, the mapping and the planner has two bodies that compute the same numbers
bit for bit (listed in :data:`sea_torchrl.twins.TWINS`): torch ops (any device; the reference) and a numba
kernel (CPU only, several times faster). Its public function takes ``backend`` and dispatches with
:func:`use_kernel`; a kernel calls :func:`kernel_threads` before it runs.

Kernels and ``fork``: numba's OpenMP pool (shared with torch, see :func:`kernel_threads`) does not survive a
``fork``, and numba kills a forked child that starts a parallel kernel. In a process forked after its parent
ran the kernels, ``auto`` therefore runs the torch ops (the same numbers, slower; one logged warning) and
``kernel`` is refused with a one-line error. Start workers with ``spawn`` (TorchRL's ``ParallelEnv(...,
mp_start_method="spawn")``) to keep the kernels in every worker.
"""

from __future__ import annotations

import logging
import os

import torch

#: ``torch`` (vectorised ops, any device), ``kernel`` (the compiled CPU loop), or ``auto`` (``kernel`` on
#: a CPU, ``torch`` elsewhere).
BACKENDS: tuple[str, ...] = ("auto", "torch", "kernel")


def check_backend(backend: str) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else a ValueError naming it."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    return backend


#: Id of the process that started numba's OpenMP pool (None until :func:`kernel_threads` starts it). A
#: forked child inherits it, so ``os.getpid() != _omp_pool_pid`` tells a child forked after the pool started.
_omp_pool_pid: int | None = None
_warned_fork = False
_FORK_MESSAGE = ("this process was forked after its parent ran numba's OpenMP kernels, which numba kills "
                 "a forked child for starting")


def forked_after_kernels() -> bool:
    """Whether this process was forked from one that had started numba's OpenMP pool (kernels unsafe here)."""
    return _omp_pool_pid is not None and _omp_pool_pid != os.getpid()


def check_fork_start(start_method: str, backend: str) -> None:
    """Refuse, before any worker starts, workers that would be forked from this process after it ran the
    kernels with ``backend='kernel'`` (they would die or refuse at their first kernel); ``auto`` and
    ``torch`` pass (a forked worker runs the torch ops), and so does every other start method.

    Examples:
        >>> check_fork_start("spawn", "kernel")
    """
    if start_method == "fork" and backend == "kernel" and _omp_pool_pid == os.getpid():
        raise RuntimeError(
            "backend 'kernel' cannot run in workers forked after this process ran numba's OpenMP kernels: "
            "start them with spawn (torch.multiprocessing.set_start_method('spawn')) or use backend auto"
        )


def use_kernel(backend: str, device: torch.device) -> bool:
    """Whether ``backend`` runs the compiled kernel for tensors on ``device``.

    ``auto`` means the kernel on a CPU, except in a process forked after its parent ran the kernels (see the
    module docstring), where it means the torch ops; ``kernel`` is then refused.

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
    if device.type != "cpu":
        if backend == "kernel":
            raise ValueError(f"backend 'kernel' runs on a CPU only; got tensors on {device}")
        return False
    if forked_after_kernels():
        if backend == "kernel":
            raise RuntimeError(_FORK_MESSAGE + "; use spawn, or backend 'auto' or 'torch'")
        _warn_forked()
        return False
    from sea_torchrl.kernel_compile import announce_compiles  # noqa: PLC0415 - it imports numba

    announce_compiles()  # a compile (not a load from numba's cache) says so, once
    return True


def _warn_forked() -> None:
    # A log record, not warnings.warn: TorchRL's ParallelEnv workers ignore every warning.
    global _warned_fork
    if not _warned_fork:
        _warned_fork = True
        logging.getLogger(__name__).warning(
            "%s: backend 'auto' runs the torch ops here (same numbers, slower); start workers with spawn to "
            "keep the kernels", _FORK_MESSAGE)


def kernel_threads() -> None:
    """Give numba's kernels as many threads as torch has (``torch.set_num_threads`` governs both).

    numba's ``omp`` threading layer loads ``libgomp.so.1``, which is torch's own copy once torch is
    imported: the kernels and torch's ops share one OpenMP pool, so neither oversubscribes the other's
    cores (measured on 2 cores stepping 64 envs: about 4,200 env-steps/s, against 2,400 with numba's
    ``workqueue`` layer or a pool of Python threads, whose threads fight torch's spinning OpenMP workers).
    Starting numba's pool resets that shared pool's size to ``NUMBA_NUM_THREADS``, so torch's count is put
    back. Records that this process started the pool (see :func:`forked_after_kernels`).
    """
    import numba  # noqa: PLC0415 - only the kernels need it, and importing it takes a while

    global _omp_pool_pid
    threads = torch.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    if _omp_pool_pid is None and numba.threading_layer() == "omp":
        _omp_pool_pid = os.getpid()
