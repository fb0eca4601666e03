"""``python -m sea_torchrl.bench suite=<name>``: speed and memory, always as ratios against a baseline run in
the same process (or the same command), never as timed tests.

Suites: ``sim`` (batched simulator vs SerialEnv; on a CPU each simulator stage's kernel vs its torch
ops), ``render`` (ray caster vs a naive one), ``mapping`` (projection and fusion vs naive versions; on a
CPU each mapping stage's kernel vs its torch ops; sim + mapping vs sim alone), ``planner`` (torch FMM vs
a scikit-fmm loop, cold and warm; the controller inside nearest-frontier episodes vs scikit-fmm at every
step, and the whole low-level pipeline's env-steps/s), ``completion`` (completion + confidence nets per
goal period for each preset, and the pipeline with completion on vs off), ``train`` (SAC: collection
decisions/s with completion on and off, learner updates/s against a full-resolution encoder, bytes per
stored transition, and the split of a training iteration).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from sea_torchrl.config import RunConfig, check, to_config

SUITES = ("sim", "render", "mapping", "planner", "completion", "train")


@dataclass
class BenchConfig(RunConfig):
    """``python -m sea_torchrl.bench``: which suite and how long."""

    suite: str = "sim"  # one of SUITES
    sizes: list[int] = field(default_factory=lambda: [1, 16, 64, 256])  # batch sizes N to sweep (suite=sim)
    planner_sizes: list[int] = field(default_factory=lambda: [16, 64])  # N per row (suite=planner)
    periods: int = 4  # goal periods per timed row (suite=planner, completion)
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


def run(cfg: BenchConfig) -> str:
    """The suite's markdown report."""
    if cfg.suite == "sim":
        from sea_torchrl.benchmarks import sim, sim_stages

        stages = "\n\n" + sim_stages.run(cfg, sizes=(64,)) if cfg.device == "cpu" else ""
        return sim.run(cfg, sizes=tuple(cfg.sizes), steps=cfg.steps) + stages
    if cfg.suite == "render":
        from sea_torchrl.benchmarks import render

        return render.run(cfg.device)
    if cfg.suite == "mapping":
        from sea_torchrl.benchmarks import mapping_core, mapping_kernels, sim

        kernels = "\n\n" + mapping_kernels.run(cfg) if cfg.device == "cpu" else ""
        return mapping_core.run(cfg.device) + kernels + "\n\n" + sim.run_mapping(cfg, steps=cfg.steps)
    if cfg.suite == "completion":
        from sea_torchrl.benchmarks import completion

        return completion.run(cfg, periods=cfg.periods)
    if cfg.suite == "train":
        from sea_torchrl.benchmarks import train

        return train.run(cfg)
    from sea_torchrl.benchmarks import fmm, planner_episodes

    episodes = planner_episodes.run(cfg, sizes=tuple(cfg.planner_sizes), periods=cfg.periods)
    return fmm.run(cfg.device, backend=cfg.backend) + "\n\n" + episodes


@hydra.main(config_path="pkg://sea_torchrl.recipes", config_name="bench", version_base="1.3")
def main(cfg: DictConfig) -> None:
    print(run(to_config(cfg)))


if __name__ == "__main__":
    main()
