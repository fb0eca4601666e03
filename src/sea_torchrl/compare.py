"""``python -m sea_torchrl.compare baseline=PATH runs=[PATH,...]``: paired differences of ``evaluate`` runs
from a baseline, with bootstrap intervals over houses (and training seeds), Holm-adjusted.

Each file is the JSON an ``evaluate`` run writes. Runs with the same ``"method"`` are training seeds of one
method. For every method and metric (CovP, ASCP, their per-episode ratio ASCP / CovP, and CovC, ASCC when
completion was on) it reports the mean paired difference method - baseline over the episodes, matched by
episode id, a 95 % bootstrap interval over houses (hierarchical over seeds when a method has several),
Holm-adjusted across all methods and metrics, and the verdict: ``better`` when the interval lies above 0,
``worse`` below, ``not resolved`` otherwise. Files whose episodes or configs do not match the baseline's are
refused, in one line naming the files and what differs. The table is printed and written to
``out_dir/compare.md``, everything to ``out_dir/compare.json``. The statistics are
:mod:`sea_torchrl.paired_stats`'s; ``docs/compare.md`` spells out the procedure.

Examples:
    >>> doc = {"covp": {"episodes": [10.0, 0.0]}, "ascp": {"episodes": [4.0, 0.0]}}
    >>> episode_values(doc, "ratio").tolist()                   # ASCP / CovP per episode (0 where CovP is 0)
    [0.4, 0.0]
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from hydra.core.config_store import ConfigStore

from sea_torchrl.cli import command
from sea_torchrl.config import check
from sea_torchrl.paired_stats import (
    bootstrap_means,
    bootstrap_p,
    holm,
    percentile_interval,
    resample_counts,
    tail_count,
)
from sea_torchrl.runs import config_diff, fingerprint, write_json, write_text

#: The metrics compared, in table order; ``ratio`` is ASCP / CovP per episode, derived from the two.
METRICS = ("covp", "ascp", "ratio", "covc", "ascc")
#: Metrics every evaluate JSON holds (CovC and ASCC only with completion on).
REQUIRED_METRICS = ("covp", "ascp")
#: Table headers of the metrics.
NAMES = {
    "covp": "CovP m^2",
    "ascp": "ASCP m^2",
    "ratio": "ASCP / CovP",
    "covc": "CovC m^2",
    "ascc": "ASCC m^2",
}
#: Config keys of an evaluate run that may differ between compared files: which policy ran (with its settings:
#: ``gain`` and ``prediction`` of policy=mapex|pipe), and how it was seeded, stored and watched
#: (:data:`~sea_torchrl.runs.RUN_LOCATION_KEYS` are left out too). Every other
#: key (the world, the episodes, the mapping, completion) must be equal.
METHOD_KEYS = ("policy", "checkpoint", "seed", "seeds", "video", "final", "gain", "prediction")
#: The top-level keys of an evaluate JSON that compare reads; ``episode_scenes`` (aligned with
#: ``episode_ids``) is the house of each episode, from the episode file the run walked.
REQUIRED_KEYS = ("method", "training_seed", "episode_ids", "episode_scenes", "episode_file", "config")


@dataclass
class CompareConfig:
    """``python -m sea_torchrl.compare``: which evaluate files, how many resamples, where results go."""

    baseline: str = ""  # the evaluate JSON every run is compared with
    runs: list[str] = field(default_factory=list)  # evaluate JSONs; the same "method" = seeds of one method
    out_dir: str = "outputs/compare"  # compare.md and compare.json go here
    resamples: int = 10_000  # bootstrap resamples per method
    level: float = 0.95  # family-wise confidence level of the intervals (Holm over methods and metrics)
    seed: int = 0  # seed of the bootstrap's generator: one seed, one table

    def __post_init__(self) -> None:
        check(bool(self.baseline), f"baseline must be the path of an evaluate JSON; got {self.baseline!r}")
        check(len(self.runs) >= 1, f"runs must be a list of >= 1 evaluate JSON paths; got {list(self.runs)}")
        check(self.resamples >= 1, f"resamples must be an int >= 1; got {self.resamples}")
        check(0 < self.level < 1, f"level must lie in (0, 1); got {self.level}")
        check(self.seed >= 0, f"seed must be an int >= 0; got {self.seed}")


ConfigStore.instance().store(name="compare_schema", node=CompareConfig)


# -------------------------------------------------------------------------------------------- the files
def load_run(path: str | Path) -> dict[str, Any]:
    """An evaluate JSON, checked to hold what compare reads.

    Raises:
        ValueError: one line naming the file: unreadable, a key missing, or episode lists of other lengths.
    """
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{path} is not a readable evaluate JSON ({err})") from None
    missing = [k for k in (*REQUIRED_KEYS, *REQUIRED_METRICS) if k not in doc]
    if missing:
        raise ValueError(f"{path} is not an evaluate JSON of this version: it lacks {missing}")
    ids = doc["episode_ids"]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path} lists an episode id twice")
    lengths = {m: len(doc[m]["episodes"]) for m in METRICS if m in doc} | {
        "scenes": len(doc["episode_scenes"])
    }
    if any(n != len(ids) for n in lengths.values()):
        raise ValueError(f"{path}: {len(ids)} episode ids but per-episode lists of lengths {lengths}")
    return doc


def episode_values(doc: dict[str, Any], metric: str) -> np.ndarray:
    """(E,) float64 per-episode finals of ``metric``, in the file's episode order; ``ratio`` is ASCP / CovP
    (0 where CovP is 0: nothing covered, nothing right)."""
    if metric != "ratio":
        return np.asarray(doc[metric]["episodes"], dtype=np.float64)
    covp, ascp = episode_values(doc, "covp"), episode_values(doc, "ascp")
    return np.divide(ascp, covp, out=np.zeros_like(covp), where=covp > 0)


def check_matching(base_path: str, base: dict[str, Any], path: str, doc: dict[str, Any]) -> None:
    """Refuse a run whose episodes (ids, houses), episode file, metrics or config differ from the baseline's.

    Raises:
        ValueError: one line naming both files and what differs.
    """
    only_run = sorted(set(doc["episode_ids"]) - set(base["episode_ids"]))
    only_base = sorted(set(base["episode_ids"]) - set(doc["episode_ids"]))
    if only_run or only_base:
        raise ValueError(
            f"{path} and {base_path} hold different episodes: {len(only_run)} only in the first "
            f"{only_run[:3]}, {len(only_base)} only in the second {only_base[:3]}"
        )
    if doc["episode_file"] != base["episode_file"]:
        raise ValueError(
            f"{path} and {base_path} walked different episode files: {doc['episode_file']!r} and "
            f"{base['episode_file']!r}"
        )
    scene = dict(zip(base["episode_ids"], base["episode_scenes"], strict=True))
    moved = [i for i, h in zip(doc["episode_ids"], doc["episode_scenes"], strict=True) if scene[i] != h]
    if moved:
        raise ValueError(f"{path} and {base_path} put episodes {moved[:3]} in different houses")
    metrics = [m for m in METRICS if (m in doc) != (m in base)]
    if metrics:
        raise ValueError(f"{path} and {base_path} differ in the metrics they hold: {metrics}")
    differ = config_diff(fingerprint(base["config"], METHOD_KEYS), fingerprint(doc["config"], METHOD_KEYS))
    if differ:
        raise ValueError(
            f"{path} and {base_path} differ at config keys {differ}: compare runs of one evaluate "
            f"config (only {list(METHOD_KEYS)} and where runs are stored may differ)"
        )


def group_methods(runs: list[tuple[str, dict[str, Any]]]) -> dict[str, list[tuple[str, dict[str, Any]]]]:
    """Runs by ``"method"``, in order of first appearance; the runs of a method are its training seeds.

    Raises:
        ValueError: one line naming the two files of one method with the same ``training_seed``.
    """
    methods: dict[str, list[tuple[str, dict[str, Any]]]] = {}
    for path, doc in runs:
        same = methods.setdefault(doc["method"], [])
        twin = next((p for p, d in same if d["training_seed"] == doc["training_seed"]), None)
        if twin is not None:
            raise ValueError(
                f"{twin} and {path} are both method {doc['method']!r} with training_seed "
                f"{doc['training_seed']}: the runs of a method must be distinct training seeds"
            )
        same.append((path, doc))
    return methods


# -------------------------------------------------------------------------------------------- the test
def _reorder(ids: list[str], target: list[str]) -> np.ndarray:
    """Indices into ``ids`` that put them in ``target``'s order (the same ids, by :func:`check_matching`)."""
    where = {episode: k for k, episode in enumerate(ids)}
    return np.array([where[episode] for episode in target], dtype=np.int64)


def compare(
    base: dict[str, Any],
    methods: dict[str, list[dict[str, Any]]],
    houses: np.ndarray,
    *,
    resamples: int,
    level: float,
    seed: int,
) -> list[dict[str, Any]]:
    """One row per method and metric: the paired difference, its Holm-adjusted interval and the verdict.

    Per method (S files) and metric: ``diff[s, e]`` = run ``s`` minus the baseline on episode ``e``
    (matched by id); the difference is ``diff.mean()``; its bootstrap replicates resample houses and seeds
    (:func:`~sea_torchrl.paired_stats.resample_counts` with ``seed``, the same draws for every metric of the
    method); p is :func:`~sea_torchrl.paired_stats.bootstrap_p`. Over the m rows, ``p_holm`` is
    :func:`~sea_torchrl.paired_stats.holm` of the p's, and each row's interval is the percentile interval at
    level ``1 - alpha p / p_holm`` (``alpha = 1 - level``), so that it excludes 0 exactly when ``p_holm <=
    alpha``; the verdict reads the interval.

    Args:
        base: the baseline's evaluate JSON.
        methods: method name -> its runs' evaluate JSONs, each checked by :func:`check_matching`.
        houses: (E,) int, the house of each of the baseline's episodes (any labels: only equality counts).
        resamples: B.
        level: family-wise confidence level.
        seed: of the bootstrap generator.

    Returns:
        dicts with ``method``, ``seeds`` (the training seeds), ``metric``, ``baseline``, ``value`` (means over
        episodes and seeds), ``difference``, ``interval`` [low, high], ``level``, ``p``, ``p_holm``,
        ``verdict``.
    """
    metrics = [m for m in METRICS if m == "ratio" or m in base]
    alpha = 1.0 - level
    tail_count(alpha / (len(methods) * len(metrics)), resamples)  # refuse too few resamples before any work
    _, house = np.unique(houses, return_inverse=True)
    rows, replicates = [], []
    for method, docs in methods.items():
        counts = resample_counts(int(house.max()) + 1, len(docs), resamples=resamples, seed=seed)
        order = [_reorder(d["episode_ids"], base["episode_ids"]) for d in docs]
        for metric in metrics:
            base_values = episode_values(base, metric)
            values = np.stack([episode_values(d, metric)[o] for d, o in zip(docs, order, strict=True)])
            diff = values - base_values
            replicates.append(bootstrap_means(diff, house, *counts))
            rows.append(
                {
                    "method": method,
                    "seeds": [d["training_seed"] for d in docs],
                    "metric": metric,
                    "baseline": float(base_values.mean()),
                    "value": float(values.mean()),
                    "difference": float(diff.mean()),
                    "p": bootstrap_p(replicates[-1]),
                }
            )
    for row, adjusted, draws in zip(rows, holm([r["p"] for r in rows]), replicates, strict=True):
        # p / p_holm >= 1 / m, so the row's alpha is at least alpha / m: tail_count above covers it.
        row_alpha = alpha * row["p"] / adjusted
        low, high = percentile_interval(draws, row_alpha)
        row.update(
            interval=[low, high],
            level=1.0 - row_alpha,
            p_holm=adjusted,
            verdict="better" if low > 0 else "worse" if high < 0 else "not resolved",
        )
    return rows


# ------------------------------------------------------------------------------------------- the output
def markdown(cfg: CompareConfig, base: dict[str, Any], houses: np.ndarray, rows: list[dict[str, Any]]) -> str:
    """The table: one line per method and metric."""
    runs = ",".join(cfg.runs)
    lines = [
        f"`python -m sea_torchrl.compare baseline={cfg.baseline} runs=[{runs}] resamples={cfg.resamples} "
        f"seed={cfg.seed}`",
        "",
        f"Paired differences from `{base['method']}` on {len(base['episode_ids'])} episodes of "
        f"`{base['episode_file']}` in {len(np.unique(houses))} houses; bootstrap over houses (and training "
        f"seeds), {cfg.resamples} resamples, Holm-adjusted over {len(rows)} comparisons at {cfg.level:.0%}.",
        "",
        "| method | seeds | metric | baseline | method | difference | interval | level | Holm p | verdict |",
        "|---|---:|---|---:|---:|---:|---|---:|---:|---|",
    ]
    for r in rows:
        f = ".3f" if r["metric"] == "ratio" else ".2f"
        low, high = r["interval"]
        lines.append(
            f"| {r['method']} | {len(r['seeds'])} | {NAMES[r['metric']]} | {r['baseline']:{f}} | "
            f"{r['value']:{f}} | {r['difference']:+{f}} | [{low:+{f}}, {high:+{f}}] | {r['level']:.2%} | "
            f"{r['p_holm']:.4f} | {r['verdict']} |"
        )
    return "\n".join(lines)


def run(cfg: CompareConfig) -> str:
    """Read, check and compare the files of ``cfg``; write ``compare.md`` and ``compare.json``; return the
    table. Every file is checked before any resampling."""
    base = load_run(cfg.baseline)
    runs = [(path, load_run(path)) for path in cfg.runs]
    for path, doc in runs:
        check_matching(cfg.baseline, base, path, doc)
    methods = group_methods(runs)
    houses = np.asarray(base["episode_scenes"], dtype=np.int64)
    rows = compare(
        base,
        {m: [d for _, d in docs] for m, docs in methods.items()},
        houses,
        resamples=cfg.resamples,
        level=cfg.level,
        seed=cfg.seed,
    )
    table = markdown(cfg, base, houses, rows)
    out = Path(cfg.out_dir)
    write_text(out / "compare.md", table + "\n")
    files = {m: [p for p, _ in docs] for m, docs in methods.items()}
    write_json(
        out / "compare.json",
        {
            "config": asdict(cfg),
            "baseline": {"file": cfg.baseline, "method": base["method"]},
            "episode_file": base["episode_file"],
            "episodes": len(base["episode_ids"]),
            "houses": int(len(np.unique(houses))),
            "files": files,
            "rows": rows,
        },
    )
    return table


@command("compare")
def main(cfg: CompareConfig) -> None:
    print(run(cfg))


if __name__ == "__main__":
    main()
