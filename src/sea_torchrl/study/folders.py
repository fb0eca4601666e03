"""Where a plan's runs live, and what state each is in.

One run is one (method, seed) of a plan, in two folders:

- ``results/<plan>/<method>/seed<k>/`` (committed to the repository): the run's small outputs,
  ``config.yaml`` (the training config; none for a control), ``metrics.json`` (the recipe's, plus a
  ``study`` block: plan, budget, what the run was asked, wall times), the evaluation's JSON
  ``<method>_<split>_seed<k>.json`` with its markdown, curve PNG (and ``test_ledger.txt`` on test), and
  ``learning_curve.csv`` (trained runs). A run is
  **done** when these are there and the ``study`` block's ``spec`` equals what the plan asks now
  (:func:`run_state`): a plan resumes on a fresh clone from these files alone.
- ``outputs/study/<plan>/<method>/seed<k>/`` (the work folder, never committed): the recipe's ``out_dir``,
  with ``state.pt``, the replay buffer, logs, ``policy.pt``; ``running.json`` while a process works on it.

Examples:
    >>> from pathlib import Path
    >>> r = RunSpec("table1", "sea", 2)
    >>> r.results(Path("results")), r.work(Path("outputs/study"))
    (PosixPath('results/table1/sea/seed2'), PosixPath('outputs/study/table1/sea/seed2'))
    >>> r.eval_name("test")
    'sea_test_seed2.json'
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sea_torchrl.runs import STATE_FILE, write_json

#: The learning curve of a trained run: one row per training episode.
CURVE_FILE = "learning_curve.csv"
#: The marker a process keeps in a work folder while it runs there.
LOCK_FILE = "running.json"
#: The states of a run, in the order status lists them.
STATES = ("done", "running", "interrupted", "to do")


@dataclass(frozen=True)
class RunSpec:
    """One run of a plan: ``method`` trained (or evaluated) with training seed ``seed``."""

    plan: str
    method: str
    seed: int

    def results(self, root: Path) -> Path:
        return Path(root) / self.plan / self.method / f"seed{self.seed}"

    def work(self, root: Path) -> Path:
        return Path(root) / self.plan / self.method / f"seed{self.seed}"

    def eval_name(self, split: str) -> str:
        """The evaluation JSON's file name (``evaluate``'s per-seed naming, with the plan's method name)."""
        return f"{self.method}_{split}_seed{self.seed}.json"


def read_json(path: Path) -> Any:
    """The JSON at ``path``, or None when it is missing or unreadable (a half-written file counts as none)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def expected_files(trained: bool, split: str, run: RunSpec) -> tuple[str, ...]:
    """The small outputs a done run has in its results folder."""
    base = ("metrics.json", run.eval_name(split))
    return (*base, "config.yaml", CURVE_FILE) if trained else base


def is_done(folder: Path, files: tuple[str, ...], spec: str) -> bool:
    """Whether ``folder`` holds every one of ``files`` and its ``metrics.json`` records this ``spec``."""
    if not all((folder / f).is_file() for f in files):
        return False
    metrics = read_json(folder / "metrics.json") or {}
    return (metrics.get("study") or {}).get("spec") == spec


def run_state(results: Path, work: Path, files: tuple[str, ...], spec: str) -> str:
    """One of :data:`STATES`: done (results complete), running (a live process holds the work folder),
    interrupted (a ``state.pt`` or a dead process's lock is there), to do."""
    if is_done(results, files, spec):
        return "done"
    lock = read_json(work / LOCK_FILE)
    if lock is not None and _alive(lock):
        return "running"
    if lock is not None or (work / STATE_FILE).is_file():
        return "interrupted"
    return "to do"


def _alive(lock: dict[str, Any]) -> bool:
    """Whether the process a lock names still runs (on another host: assumed so)."""
    if lock.get("host") != socket.gethostname():
        return True
    try:
        os.kill(int(lock.get("pid", -1)), 0)
    except (OSError, ValueError):
        return False
    return True


class Lock:
    """``with Lock(work):`` marks the work folder as running (pid, host, start time); removed on exit."""

    def __init__(self, work: Path) -> None:
        self.path = Path(work) / LOCK_FILE

    def __enter__(self) -> Lock:
        write_json(self.path, {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()})
        return self

    def __exit__(self, *exc: object) -> None:
        self.path.unlink(missing_ok=True)
