"""One line on stderr when a process compiles the package's numba CPU kernels, and none when it loads them.

Every kernel is ``@numba.njit(cache=True)``: its machine code goes to numba's on-disk cache (``__pycache__``
beside its source, a user cache folder where that is not writable, or ``NUMBA_CACHE_DIR``), so only the
first process on a machine, or the first after a kernel's source changed, compiles them (tens of seconds
on 2 cores, spread over the first steps of a run); later processes load them. numba announces only real
compiles (a cache hit is silent), so :func:`announce_compiles`, which
:func:`~sea_torchrl.backend.use_kernel` calls before the first kernel runs, listens to them and prints
:data:`MESSAGE` at the first, so that a run sitting at 0 % says why. :func:`compiled` lists what this
process compiled.

Examples:
    >>> announce_compiles()
    >>> isinstance(compiled(), list)
    True
"""

from __future__ import annotations

import sys

from numba.core import event
from tqdm import tqdm

#: Printed (once per process, on stderr) when the first of the package's kernels compiles.
MESSAGE = "compiling CPU kernels (once; numba caches them on disk, so later runs load them)"


class _CompileListener(event.Listener):
    """Records the package's kernels numba compiles, and prints :data:`MESSAGE` at the first."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def on_start(self, ev: event.Event) -> None:
        func = getattr(ev.data.get("dispatcher"), "py_func", None)
        module = getattr(func, "__module__", "") or ""
        if module.split(".")[0] != "sea_torchrl":
            return
        if not self.names:
            tqdm.write(MESSAGE, file=sys.stderr)  # above any progress bar, not through it
        self.names.append(f"{module}.{func.__qualname__}")

    def on_end(self, ev: event.Event) -> None:
        pass


_listener: _CompileListener | None = None


def announce_compiles() -> None:
    """Start listening to numba's compiles (idempotent): :data:`MESSAGE` at the first of a kernel."""
    global _listener
    if _listener is None:
        _listener = _CompileListener()
        event.register("numba:compile", _listener)


def compiled() -> list[str]:
    """The kernels (``module.function``) this process compiled since :func:`announce_compiles`; empty when
    every one came from the cache."""
    return list(_listener.names) if _listener is not None else []
