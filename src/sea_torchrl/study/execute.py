"""Run a plan: every (method, seed) trained at the budget and evaluated, skipping what is done; then compare.

:func:`run_plan` walks the plan's runs in order (methods, then seeds). A done run (:func:`~sea_torchrl.study.
folders.run_state`) is skipped; any other is trained in its work folder by ``train.run`` (which resumes an
interrupted run from its ``state.pt``, through the recipe's own resume) and evaluated into its results
folder by ``evaluate.run`` (``final=true`` on test: evaluate refuses test otherwise and logs the look in
the folder's ``test_ledger.txt``); its small outputs are then copied there. Once every run is done,
``compare`` runs every method against the plan's baseline (its first seed's JSON) into
``results/<plan>/compare/``.

The evaluation JSON is ``evaluate``'s, renamed ``<method>_<split>_seed<k>.json`` with ``method`` set to the
plan's row name (every SEA ablation is ``recipe=sac``, which evaluate names ``sac``; compare groups files by
``method``), and ``evaluate_method`` keeping evaluate's own name. Every row is evaluated under the plan's
shared evaluate config (so compare accepts the files); what differs per row is the policy, its checkpoint
and the seed.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sea_torchrl.cli import compose_config, config_module
from sea_torchrl.config import to_config
from sea_torchrl.runs import write_json, write_text
from sea_torchrl.study.curves import plot_learning_curves
from sea_torchrl.study.folders import CURVE_FILE, Lock, RunSpec, expected_files, read_json, run_state
from sea_torchrl.study.plans import Method, Plan


@dataclass(frozen=True)
class Settings:
    """A plan as run now: the plan, with the command line's budget, seeds and episodes, and the folders."""

    plan: Plan
    budget: int
    seeds: tuple[int, ...]
    episodes: int
    results: Path
    work: Path
    stop_after: int = 0  # stop a training run as if killed after this many decisions (tests); 0 = never
    progress: bool = False

    def runs(self) -> list[tuple[Method, RunSpec]]:
        return [(m, RunSpec(self.plan.name, m.name, s)) for m in self.plan.methods for s in self.seeds]

    def spec(self, method: Method) -> str:
        """What a run of ``method`` is asked to be: a done run must record exactly this."""
        return json.dumps({
            "budget": self.budget if method.trained else 0,
            "recipe": method.recipe,
            "policy": method.policy,
            "train": [*self.plan.train_overrides, *method.overrides] if method.trained else [],
            "evaluate": [*self.plan.eval_overrides, *method.eval_overrides],
            "split": self.plan.split,
            "episodes": self.episodes,
        }, sort_keys=True)

    def files(self, method: Method, run: RunSpec) -> tuple[str, ...]:
        return expected_files(method.trained, self.plan.split, run)

    def state(self, method: Method, run: RunSpec) -> str:
        return run_state(run.results(self.results), run.work(self.work), self.files(method, run),
                         self.spec(method))


def _compose(name: str, overrides: list[str]) -> Any:
    with config_module():
        return to_config(compose_config(name, overrides))


def train_overrides(s: Settings, method: Method, run: RunSpec) -> list[str]:
    """The ``train`` command line of a run, its budget turned into whole collector batches of decisions.

    Raises:
        ValueError: the budget is less than one batch of the recipe.
    """
    base = [f"recipe={method.recipe}", *s.plan.train_overrides, *method.overrides, f"seed={run.seed}",
            f"out_dir={run.work(s.work)}", f"recipe.progress={str(s.progress).lower()}",
            f"recipe.stop_after={s.stop_after}"]
    cfg = _compose("train", base)
    recipe = cfg.recipe
    batch = recipe.frames_per_batch
    batch = batch(cfg.env.num_envs) if callable(batch) else batch
    decisions = s.budget // cfg.planner.goal_period // batch * batch
    if decisions < batch:
        raise ValueError(f"budget ({s.budget} env-steps) is less than one batch of recipe={method.recipe} "
                         f"({batch} decisions of {cfg.planner.goal_period} env-steps)")
    return [*base, f"recipe.total_frames={decisions}"]


def evaluate_overrides(s: Settings, method: Method, run: RunSpec) -> list[str]:
    """The ``evaluate`` command line of a run (``final=true`` on test), writing into its results folder."""
    out = [*s.plan.eval_overrides, *method.eval_overrides, f"policy={method.policy}", f"seed={run.seed}",
           f"split={s.plan.split}", f"episodes={s.episodes}", f"final={str(s.plan.split == 'test').lower()}",
           f"out_dir={run.results(s.results)}"]
    if method.trained:
        out.append(f"checkpoint={run.work(s.work) / 'policy.pt'}")
    return out


def curve_from_logs(work: Path, goal_period: int) -> str:
    """``learning_curve.csv`` from a run's CSV logs (``logs/<name>/scalars/episode/<key>.csv``, one
    ``decisions,value`` row per training episode): ``env_steps`` and every logged key, one row per episode."""
    columns: dict[str, list[list[str]]] = {}
    for path in sorted(work.glob("logs/*/scalars/episode/*.csv")):
        columns[path.stem] = [r.split(",") for r in path.read_text().splitlines() if r]
    keys = [k for k in ("return", "covp", "ascp", "covc", "ascc") if k in columns]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["env_steps", *keys])
    rows = min((len(columns[k]) for k in keys), default=0)
    for i in range(rows):
        writer.writerow([int(columns[keys[0]][i][0]) * goal_period, *(columns[k][i][1] for k in keys)])
    return buf.getvalue()


def _rename_evaluation(folder: Path, written: dict[str, Any], run: RunSpec, split: str) -> Path:
    """Rename evaluate's files of this run to the plan's method name (module docstring); the JSON's path."""
    from sea_torchrl.evaluate import result_path

    source = result_path(folder, written["method"], split, None)
    target = folder / run.eval_name(split)
    doc = {**written, "method": run.method, "evaluate_method": written["method"], "training_seed": run.seed}
    write_json(target, doc)
    if source != target:
        for suffix in (".md", "_curves.png"):
            old = source.with_name(source.stem + suffix) if suffix != ".md" else source.with_suffix(".md")
            if old.exists():
                new = target.with_name(target.stem + suffix) if suffix != ".md" else target.with_suffix(".md")
                old.replace(new)
        source.unlink(missing_ok=True)
    return target


def run_one(s: Settings, method: Method, run: RunSpec) -> dict[str, Any]:
    """Train (or resume) and evaluate one run, copy its small outputs; its ``study`` block."""
    from sea_torchrl import evaluate, train

    results, work = run.results(s.results), run.work(s.work)
    results.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {"plan": s.plan.name, "method": method.name, "seed": run.seed,
                              "spec": s.spec(method)}
    with Lock(work):
        metrics: dict[str, Any] = {}
        if method.trained:
            start = time.perf_counter()
            cfg = _compose("train", train_overrides(s, method, run))
            metrics = {k: v for k, v in train.run(cfg).items() if k != "summary"}
            record["train_s_this_process"] = round(time.perf_counter() - start, 1)
            record["env_steps"] = metrics["decisions"] * cfg.planner.goal_period
            record["train_wall_s"] = metrics["wall_s"]  # the loop's time over every resume
            write_text(results / "config.yaml", (work / "config.yaml").read_text())
            write_text(results / CURVE_FILE, curve_from_logs(work, cfg.planner.goal_period))
        start = time.perf_counter()
        ecfg = _compose("evaluate", evaluate_overrides(s, method, run))
        evaluate.run(ecfg)
        record["eval_s"] = round(time.perf_counter() - start, 1)
        written = read_json(evaluate.result_path(results, _evaluate_name(ecfg, method), s.plan.split))
        _rename_evaluation(results, written, run, s.plan.split)
        write_json(results / "metrics.json", {**metrics, "study": record})  # last: it marks the run done
    return record


def _evaluate_name(ecfg: Any, method: Method) -> str:
    """The method name evaluate gives a run: a checkpoint's recipe (``sac``, ``semexp``), else evaluate's
    own name of the policy."""
    from sea_torchrl.evaluate import method_name

    return method.recipe if method.trained else method_name(ecfg)


def compare_plan(s: Settings) -> str | None:
    """``compare`` of every method against the baseline's first seed, into ``results/<plan>/compare/``;
    None while a run is not done."""
    from sea_torchrl.compare import CompareConfig
    from sea_torchrl.compare import run as compare

    runs = s.runs()
    if any(s.state(m, r) != "done" for m, r in runs):
        return None
    base = next(r for m, r in runs if m.name == s.plan.baseline)
    others = [r for m, r in runs if m.name != s.plan.baseline]
    path = lambda r: str(r.results(s.results) / r.eval_name(s.plan.split))  # noqa: E731
    cfg = CompareConfig(baseline=path(base), runs=[path(r) for r in others],
                        out_dir=str(s.results / s.plan.name / "compare"))
    return compare(cfg)


def run_plan(s: Settings) -> dict[str, Any]:
    """Every run not done, in order, then compare and the learning-curve figure (:mod:`.curves`); what was
    skipped, run and compared, and the figure's path."""
    skipped, ran = [], []
    for method, run in s.runs():
        state = s.state(method, run)
        if state == "done":
            skipped.append(f"{run.method}/seed{run.seed}")
            continue
        if state == "running":
            lock = Lock(run.work(s.work)).path
            raise ValueError(f"{lock} names a running process: wait for it, or delete the file if that "
                             "process is gone")
        print(f"study {s.plan.name}: {run.method} seed {run.seed} ({state})")
        run_one(s, method, run)
        ran.append(f"{run.method}/seed{run.seed}")
    table = compare_plan(s)
    figure = plot_learning_curves(s)
    return {"skipped": skipped, "ran": ran, "compare": table, "curves": figure}
