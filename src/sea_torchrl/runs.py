"""Run machinery every recipe uses: config fingerprint, atomic checkpoints, logger, timings, stop-after.

A recipe's run folder (``out_dir``) holds ``config.yaml``, a resumable ``state.pt`` written atomically
(:func:`save_checkpoint`), CSV logs under ``logs/`` (:func:`make_logger`), ``metrics.json`` and
``report.md`` (:func:`write_json`, :func:`write_text`). Rerunning the same command on the same folder
resumes: :func:`load_checkpoint` refuses a state written by a run of another config, naming the keys that
differ (:func:`fingerprint` leaves out the keys that change how a run is watched or stored, not what it
computes), and :func:`make_logger` drops the CSV rows logged after the saved step so that they are logged
once. :class:`StopAfter` stops a run as if it were killed, for tests of resume.

Examples:
    >>> import tempfile
    >>> from pathlib import Path
    >>> folder = Path(tempfile.mkdtemp())
    >>> fp = fingerprint({"seed": 0, "out_dir": "a", "recipe": {"lr": 1e-3}})
    >>> save_checkpoint(folder / STATE_FILE, {"step": 3}, fp)
    >>> load_checkpoint(folder / STATE_FILE, fp)["step"]
    3
    >>> load_checkpoint(folder / STATE_FILE, fingerprint({"seed": 1, "recipe": {"lr": 1e-3}}))
    Traceback (most recent call last):
    ...
    ValueError: ... belongs to a run of another config (differs at ['seed']): use another out_dir, ...
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

from sea_torchrl.atomic import atomic_write
from sea_torchrl.torch_files import read_torch_file

#: The resumable training state inside a run folder.
STATE_FILE = "state.pt"
#: Config keys that never change what a run computes: where it runs, where its scenes are cached, and how
#: it is watched (every recipe has these fields).
RUN_LOCATION_KEYS: tuple[str, ...] = (
    "out_dir",
    "env.scene_cache",
    "recipe.stop_after",
    "recipe.logger",
    "recipe.log_every",
    "recipe.progress",
    "recipe.checkpoint_every",
)
#: Logger backends of :func:`torchrl.record.loggers.get_logger` ("" = no logger).
LOGGERS: tuple[str, ...] = ("csv", "tensorboard", "wandb", "mlflow", "")


class TrainingInterrupted(RuntimeError):
    """Raised by :class:`StopAfter`: the run stops as if killed, keeping what its last checkpoint saved."""


class StopAfter:
    """Counts the steps of this process and raises :class:`TrainingInterrupted` once ``limit`` are done.

    ``limit = 0`` never stops. Tests set it to interrupt a run between two checkpoints, then rerun the
    command to check that the resumed run ends where an uninterrupted one does.

    Examples:
        >>> stop = StopAfter(2)
        >>> stop.step(); stop.step()
        Traceback (most recent call last):
        ...
        sea_torchrl.runs.TrainingInterrupted: stop_after=2 reached (steps of this process)
    """

    def __init__(self, limit: int) -> None:
        if not isinstance(limit, int) or limit < 0:
            raise ValueError(f"stop_after must be an int >= 0; got {limit!r}")
        self.limit, self.done = limit, 0

    def step(self, count: int = 1) -> None:
        self.done += count
        if self.limit and self.done >= self.limit:
            raise TrainingInterrupted(f"stop_after={self.limit} reached (steps of this process)")


class Timings:
    """Wall-clock seconds per named phase: ``with timings("evaluate"): ...``; :meth:`summary` for JSON."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.count: dict[str, int] = defaultdict(int)

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.total[name] += time.perf_counter() - start
            self.count[name] += 1

    def summary(self) -> dict[str, dict[str, float]]:
        return {k: {"seconds": round(v, 3), "calls": self.count[k]} for k, v in self.total.items()}


# ------------------------------------------------------------------------------------ config fingerprint
def flatten_config(config: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``: dotted key paths, as on the command line."""
    out: dict[str, Any] = {}
    for k, v in config.items():
        key = f"{prefix}{k}"
        out.update(flatten_config(v, key + ".") if isinstance(v, dict) else {key: v})
    return out


def fingerprint(config: dict[str, Any], ignore: Iterable[str] = ()) -> str:
    """JSON of the flattened config without :data:`RUN_LOCATION_KEYS` and ``ignore`` (a key there also drops
    every key under it: ``prediction`` drops ``prediction.views``): equal fingerprints, equal results.

    Examples:
        >>> fingerprint({"seed": 0, "prediction": {"views": 8}}, ignore=("prediction",))
        '{"seed": 0}'
    """
    skip = set(RUN_LOCATION_KEYS) | set(ignore)
    flat = flatten_config(config)
    kept = {k: v for k, v in flat.items() if not any(k == s or k.startswith(s + ".") for s in skip)}
    return json.dumps(kept, sort_keys=True, default=str)


def config_diff(saved: str, now: str) -> list[str]:
    """The sorted key paths whose values differ between two :func:`fingerprint` strings."""
    a, b = json.loads(saved or "{}"), json.loads(now or "{}")
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


# -------------------------------------------------------------------------------------------- checkpoints
def save_checkpoint(path: str | Path, payload: dict[str, Any], fingerprint: str) -> None:
    """``torch.save`` ``payload`` plus the run's ``fingerprint`` atomically (readable with
    ``weights_only=True``: tensors, numbers, strings, lists and dicts only)."""
    data = {**payload, "fingerprint": fingerprint}
    atomic_write(path, lambda f: torch.save(data, f))


def load_checkpoint(path: str | Path, fingerprint: str) -> dict[str, Any]:
    """What :func:`save_checkpoint` wrote, after checking it belongs to a run of this config.

    Raises:
        ValueError: in one line, naming the file: unreadable, or written by a run of another config (with
            the keys that differ).
    """
    try:
        payload = read_torch_file(path, "training state")
    except ValueError as err:
        raise ValueError(f"{err}; delete it to start the run over") from None
    if not isinstance(payload, dict) or "fingerprint" not in payload:
        raise ValueError(f"{path} is not a training state of this package (no config fingerprint)")
    if payload["fingerprint"] != fingerprint:
        diff = config_diff(payload["fingerprint"], fingerprint)
        raise ValueError(
            f"{path} belongs to a run of another config (differs at {diff[:5]}): use another "
            "out_dir, or delete the state to start over"
        )
    return payload


# -------------------------------------------------------------------------------------------- outputs
def finished_run(out: Path, decisions: int, policy_file: str) -> dict[str, Any] | None:
    """``out/metrics.json``'s content when ``out`` holds a finished run of ``decisions`` decisions (its
    metrics and its ``policy_file`` written, as a recipe's last step writes them), else None; says so."""
    metrics = out / "metrics.json"
    if not (metrics.exists() and (out / policy_file).exists()):
        return None
    result = json.loads(metrics.read_text())
    if result.get("decisions") != decisions:
        return None
    print(f"{out} is a finished run ({result['decisions']} decisions): nothing to do")
    return result


def write_json(path: str | Path, value: Any) -> Path:
    """Write ``value`` as indented JSON, atomically; returns the path."""
    return write_text(path, json.dumps(value, indent=1))


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` atomically (creating the folder); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = text.encode()
    atomic_write(path, lambda f: f.write(data))
    return path


# ------------------------------------------------------------------------------------------------ logging
def make_logger(backend: str, out: Path, name: str, resume_step: int | None) -> Any:
    """A torchrl logger under ``out/logs`` (None for ``""``); resuming drops CSV rows after the step."""
    if backend not in LOGGERS:
        raise ValueError(f"logger must be one of {LOGGERS}; got {backend!r}")
    if not backend:
        return None
    from torchrl.record.loggers import get_logger

    logs = Path(out) / "logs"
    if backend == "csv" and resume_step is not None:
        truncate_csv_logs(logs / name / "scalars", resume_step)
    return get_logger(backend, logger_name=str(logs), experiment_name=name)


def truncate_csv_logs(folder: Path, step: int) -> None:
    """Drop the rows of every ``step,value`` CSV under ``folder`` logged after ``step``, and all ``final/``
    rows: a resumed run logs them again."""
    for path in folder.rglob("*.csv") if folder.is_dir() else ():
        final = path.relative_to(folder).parts[0] == "final"
        rows = [r for r in path.read_text().splitlines() if r and not final and int(r.split(",")[0]) <= step]
        write_text(path, "".join(r + "\n" for r in rows))


def log_scalars(logger: Any, values: dict[str, float | None], step: int) -> None:
    """Log every finite value of ``values`` at ``step`` (nothing when ``logger`` is None)."""
    if logger is not None:
        for k, v in values.items():
            if v is not None and math.isfinite(v):
                logger.log_scalar(k, float(v), step=step)
