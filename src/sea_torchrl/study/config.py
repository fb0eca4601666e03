"""``python -m sea_torchrl.study``'s config: which plan, what to do with it, and the command line's changes
to the plan's budget, seeds and episodes (``recipes/study.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hydra.core.config_store import ConfigStore

from sea_torchrl.config import check
from sea_torchrl.study.execute import Settings
from sea_torchrl.study.plans import PLANS

#: What the command does: run the plan (the default), or print its status (``study status plan=...``).
ACTIONS = ("run", "status")


@dataclass
class StudyConfig:
    """``python -m sea_torchrl.study [status] plan=<name>``: run a declared plan, or print its status."""

    # one of PLANS (sea_torchrl.study.plans): smoke, table1, table2, tune_sea, tune_semexp, tune_impact
    plan: str = ""
    action: str = "run"  # run or status (the word status before the overrides sets it)
    budget: int = 0  # low-level env-steps per training run; 0 = the plan's (table1 / table2: 200000)
    seeds: list[int] = field(default_factory=list)  # training seeds; [] = the plan's (tables: [0, 1, 2])
    episodes: int = 0  # evaluation episodes of the plan's split; 0 = the plan's (tables: 100 on test)
    results_dir: str = "results"  # the committed small outputs: <results_dir>/<plan>/<method>/seed<k>/
    work_dir: str = "outputs/study"  # the runs' out_dir (state.pt, buffers, logs): never committed
    stop_after: int = 0  # stop a training run as if killed after this many decisions (tests); 0 = never
    progress: bool = False  # the recipes' tqdm bars

    def __post_init__(self) -> None:
        check(self.action in ACTIONS, f"action must be one of {ACTIONS}; got {self.action!r}")
        check(isinstance(self.budget, int) and self.budget >= 0,
              f"budget must be an int >= 0; got {self.budget}")
        check(self.episodes >= 0, f"episodes must be an int >= 0; got {self.episodes}")
        distinct = len(set(self.seeds)) == len(self.seeds)
        check(all(isinstance(s, int) and s >= 0 for s in self.seeds) and distinct,
              f"seeds must be distinct ints >= 0; got {list(self.seeds)}")
        check(self.stop_after >= 0, f"stop_after must be an int >= 0; got {self.stop_after}")
        # last: config_help probes each key with plan at its default (''), so the others' checks come first
        check(self.plan in PLANS, f"plan must be one of {tuple(PLANS)}; got {self.plan!r}")

    def settings(self) -> Settings:
        """The plan with this command line's budget, seeds and episodes."""
        plan = PLANS[self.plan]
        return Settings(
            plan=plan,
            budget=self.budget or plan.budget,
            seeds=tuple(self.seeds) or plan.seeds,
            episodes=self.episodes or plan.episodes,
            results=Path(self.results_dir),
            work=Path(self.work_dir),
            stop_after=self.stop_after,
            progress=self.progress,
        )


ConfigStore.instance().store(name="study_schema", node=StudyConfig)
