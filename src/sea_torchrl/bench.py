"""``python -m sea_torchrl.bench suite=<name>``: speed and memory, always as ratios against a baseline run in
the same process (or the same command), never as timed tests.

Suites: ``sim`` (batched simulator vs SerialEnv; on a CPU each simulator stage's kernel vs its torch
ops), ``render`` (ray caster vs a naive one), ``mapping`` (projection and fusion vs naive versions; on a
CPU each mapping stage's kernel vs its torch ops; sim + mapping vs sim alone), ``planner`` (torch FMM vs
a scikit-fmm loop, cold and warm; the controller inside nearest-frontier episodes vs scikit-fmm at every
step, and the whole low-level pipeline's env-steps/s), ``completion`` (completion + confidence nets per
goal period for each preset, and the pipeline with completion on vs off), ``train`` (SAC: collection
decisions/s with completion on and off, learner updates/s against a full-resolution encoder, bytes per
stored transition, and the split of a training iteration), ``scale`` (collection decisions/s with K
workers, local and Ray, against the learner's updates/s). Every table of ``sim`` and ``mapping`` is at
the batch sizes asked for (``sizes=[16]``), or at its own when none are. ``gym_goal``: decisions/s of the
gymnasium goal env against the TorchRL env it wraps, at N = 1 and the vector env at N = 16.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore

from sea_torchrl.cli import command
from sea_torchrl.config import RunConfig, check

SUITES = ("sim", "render", "mapping", "planner", "completion", "train", "explorers", "scale", "gym_goal",
          "worlds")
#: The batch sizes of each table of suite=sim and suite=mapping when ``sizes`` is not given.
DEFAULT_SIZES: dict[str, tuple[int, ...]] = {
    "sim": (1, 16, 64, 256),
    "sim stages": (64,),
    "mapping": (16, 64),
}


@dataclass
class BenchConfig(RunConfig):
    """``python -m sea_torchrl.bench``: which suite and how long."""

    suite: str = "sim"  # one of SUITES
    # batch sizes N of every table of suite=sim and suite=mapping; [] = each table's own (DEFAULT_SIZES: sim
    # 1, 16, 64, 256 and its stage table 64; mapping 16, 64)
    sizes: list[int] = field(default_factory=list)
    planner_sizes: list[int] = field(default_factory=lambda: [16, 64])  # N per row (suite=planner)
    periods: int = 4  # goal periods per timed row (suite=planner, completion, gym_goal)
    steps: int = 60  # timed steps per configuration (suite=sim)

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.suite in SUITES, f"suite must be one of {SUITES}; got {self.suite!r}")
        check(all(n >= 1 for n in self.sizes), f"sizes must all be >= 1; got {list(self.sizes)}")
        check(self.steps >= 2, f"steps must be >= 2; got {self.steps}")
        check(all(n >= 1 for n in self.planner_sizes),
              f"planner_sizes must all be >= 1; got {list(self.planner_sizes)}")
        check(self.periods >= 1, f"periods must be >= 1; got {self.periods}")


ConfigStore.instance().store(name="bench_schema", node=BenchConfig)


def sizes_of(cfg: BenchConfig, table: str) -> tuple[int, ...]:
    """The batch sizes of a table: those asked for (``sizes=[...]``), else the table's own."""
    return tuple(cfg.sizes) or DEFAULT_SIZES[table]


def run(cfg: BenchConfig) -> str:
    """The suite's markdown report."""
    if cfg.suite == "sim":
        from sea_torchrl.benchmarks import sim, sim_stages

        cpu = cfg.device == "cpu"
        stages = "\n\n" + sim_stages.run(cfg, sizes=sizes_of(cfg, "sim stages")) if cpu else ""
        return sim.run(cfg, sizes=sizes_of(cfg, "sim"), steps=cfg.steps) + stages
    if cfg.suite == "render":
        from sea_torchrl.benchmarks import render

        return render.run(cfg.device)
    if cfg.suite == "mapping":
        from sea_torchrl.benchmarks import mapping_core, mapping_kernels, sim

        sizes = sizes_of(cfg, "mapping")
        kernels = "\n\n" + mapping_kernels.run(cfg, sizes=sizes) if cfg.device == "cpu" else ""
        core = mapping_core.run(cfg.device, sizes=sizes)
        return core + kernels + "\n\n" + sim.run_mapping(cfg, sizes=sizes, steps=cfg.steps)
    if cfg.suite == "completion":
        from sea_torchrl.benchmarks import completion

        return completion.run(cfg, periods=cfg.periods)
    if cfg.suite == "train":
        from sea_torchrl.benchmarks import train

        return train.run(cfg)
    if cfg.suite == "scale":  # collection decisions/s against workers, local and Ray (docs/scaling.md)
        from sea_torchrl.benchmarks import scale

        return scale.run(cfg, periods=cfg.periods)
    if cfg.suite == "explorers":  # ms per env per decision of the explorers (docs/explorers.md, issue 20)
        from sea_torchrl.benchmarks import explorers

        return explorers.run(cfg, sizes=tuple(cfg.sizes) or (16,), periods=cfg.periods)
    if cfg.suite == "worlds":  # the perception and fusion worlds' cost per low-level step (docs/results.md)
        from sea_torchrl.benchmarks import worlds

        return worlds.run(cfg, sizes=tuple(cfg.sizes) or (16,))
    if cfg.suite == "gym_goal":  # the gymnasium face vs the TorchRL env (docs/gymnasium.md)
        from sea_torchrl.benchmarks import gym_goal

        return gym_goal.run(cfg, periods=cfg.periods)
    from sea_torchrl.benchmarks import fmm, planner_episodes

    episodes = planner_episodes.run(cfg, sizes=tuple(cfg.planner_sizes), periods=cfg.periods)
    return fmm.run(cfg.device, backend=cfg.backend) + "\n\n" + episodes


@command("bench")
def main(cfg: BenchConfig) -> None:
    print(run(cfg))


if __name__ == "__main__":
    main()
