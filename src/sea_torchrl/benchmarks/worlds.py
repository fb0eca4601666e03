"""``bench suite=worlds``: the cost of the perception and fusion worlds, in one process.

One low-level step of :func:`~sea_torchrl.envs.make_low_level_env` (simulator, mapping, metrics) under three
worlds, each its own env on the same houses, stepped in alternating rounds so that they share the machine's
load: the pre-issue-14 pipeline (uniform noise, last-write fusion: its numbers bit for bit), issue 14's
first world (viewpoint noise drawn anew per frame, vote fusion) and today's defaults (persistent viewpoint
noise, best-view fusion). CPU time per step (``time.process_time``: all threads), the minimum and the median
over the rounds, and the ratio of the minima against the pre-issue-14 pipeline (docs/results.md, World v3).
"""

from __future__ import annotations

import time

import torch

from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.envs import make_low_level_env
from sea_torchrl.sim.segmentation import SegmentationNoise

#: (name, noise, fusion) of each world; the first is the baseline.
WORLDS: tuple[tuple[str, SegmentationNoise, str], ...] = (
    ("uniform noise + last (pre-issue-14)", SegmentationNoise(model="uniform"), "last"),
    ("viewpoint, persistence 0 + votes (issue 14 first)",
     SegmentationNoise(persistence=0.0, misread_near=0.2, misread_far=0.85, misread_grazing=0.85), "votes"),
    ("viewpoint, persistence 0.8 + best_view (defaults)", SegmentationNoise(), "best_view"),
)


def run(cfg: RunConfig, sizes: tuple[int, ...] = (16,), steps: int = 20, rounds: int = 3) -> str:
    """The markdown table: one row per batch size and world."""
    rows = ["Low-level step (sim + mapping + metrics) per world, one process, alternating rounds of "
            f"{steps} random steps, {rounds} rounds, device={cfg.device}, "
            f"torch threads={torch.get_num_threads()}", "",
            "| N | world | CPU ms per step, min | median | vs pre-issue-14 |", "|---:|---|---:|---:|---:|"]
    for n in sizes:
        runs = []
        for _, noise, fusion in WORLDS:
            world = RunConfig(env=EnvConfig(num_envs=n, num_scenes=cfg.env.num_scenes, noise=noise),
                              mapping=MappingConfig(fusion=fusion), seed=cfg.seed, device=cfg.device,
                              backend=cfg.backend)
            env = make_low_level_env(world)
            gen = torch.Generator().manual_seed(cfg.seed)
            td = env.reset()
            for _ in range(3):  # compile and fill the caches outside the timing
                td = env.step(td.set("action", torch.randint(3, (n,), generator=gen)))["next"]
            runs.append([env, td, gen, []])
        for _ in range(rounds):
            for entry in runs:
                env, td, gen, times = entry
                start = time.process_time()
                for _ in range(steps):
                    td = env.step(td.set("action", torch.randint(3, (n,), generator=gen)))["next"]
                times.append((time.process_time() - start) / steps)
                entry[1] = td
        base = min(runs[0][3])
        for (name, _, _), (*_, times) in zip(WORLDS, runs, strict=True):
            median = sorted(times)[len(times) // 2]
            rows.append(f"| {n} | {name} | {1e3 * min(times):.1f} | {1e3 * median:.1f} | "
                        f"{min(times) / base:.2f}x |")
    return "\n".join(rows)


__all__ = ["WORLDS", "run"]
