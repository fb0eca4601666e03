"""The explorers' cost per env per decision on real local maps, the prediction-guided ones (issue 20) against
nearest frontier in the same process.

:func:`~sea_torchrl.envs.make_env` runs ``periods`` goal periods of nearest-frontier episodes on the val
houses with completion on (so the maps carry ``m_cmplt`` and ``m_conf``) at each batch size N, keeping the
tensordict of every decision. Each explorer then decides on the same tensordicts, the explorers alternating
over ``rounds`` rounds (a load that drifts during the run hits them alike), the fastest round kept: ms per env
per decision and its ratio to nearest frontier (one geodesic distance field per env, the least any of them
does). The issue's target for ``mapex`` and ``pipe`` is 20 ms per env per decision at N = 16 on 2 cores.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import torch

from sea_torchrl.config import RunConfig

#: The explorers timed, by the name their evaluate runs carry, as (policy, gain).
EXPLORERS = {
    "nearest_frontier": ("nearest_frontier", "coverage"),
    "confidence_frontier": ("confidence_frontier", "coverage"),
    "mapex": ("mapex", "coverage"),
    "mapex_semantic": ("mapex", "semantic"),
    "pipe": ("pipe", "coverage"),
    "pipe_semantic": ("pipe", "semantic"),
}
#: The issue's target, ms per env per decision at N = 16.
TARGET_MS = 20.0


def decision_tensordicts(cfg: RunConfig, n: int, periods: int) -> list:
    """The tensordicts of ``periods`` nearest-frontier decisions of ``n`` val envs with completion on."""
    from sea_torchrl.envs import make_env
    from sea_torchrl.evaluate import EvaluateConfig, make_policy

    run_cfg = EvaluateConfig(**{**{f: getattr(cfg, f) for f in RunConfig.__dataclass_fields__},
                                "policy": "nearest_frontier", "split": "val",
                                "completion": replace(cfg.completion, enabled=True),
                                "env": replace(cfg.env, split="val", num_envs=n)})
    env = make_env(run_cfg, num_envs=n)
    policy = make_policy(run_cfg, env.base_env.scenes.resolution)
    td = env.reset()
    kept = []
    for _ in range(periods):
        kept.append(td.clone())
        td = env.step(policy(td))["next"]
    return kept


def time_explorers(cfg: RunConfig, tds: list, rounds: int) -> dict[str, float]:
    """Fastest round's seconds per decision of each of :data:`EXPLORERS` over ``tds``."""
    from sea_torchrl.evaluate import EvaluateConfig, make_policy

    base = {f: getattr(cfg, f) for f in RunConfig.__dataclass_fields__}
    resolution = cfg.env.house.resolution
    policies = {}
    for name, (policy, gain) in EXPLORERS.items():
        run_cfg = EvaluateConfig(**{**base, "policy": policy, "gain": gain,
                                    "completion": replace(cfg.completion, enabled=True)})
        policies[name] = make_policy(run_cfg, resolution)
        policies[name](tds[0].clone())  # warm-up: kernels, caches
    best = {name: math.inf for name in policies}
    for _ in range(rounds):
        for name, policy in policies.items():
            copies = [td.clone() for td in tds]
            start = time.perf_counter()
            for td in copies:
                policy(td)
            best[name] = min(best[name], (time.perf_counter() - start) / len(tds))
    return best


def run(cfg: RunConfig, sizes: tuple[int, ...] = (16,), periods: int = 4, rounds: int = 3) -> str:
    """The markdown table: per N, each explorer's ms per env per decision, and its ratio to nearest
    frontier's."""
    torch.manual_seed(cfg.seed)
    lines = [
        f"Explorers per decision, completion on, {periods} decisions of val episodes, fastest of {rounds} "
        f"alternating rounds, {torch.get_num_threads()} threads (target for mapex / pipe: <= {TARGET_MS:g} "
        "ms per env at N = 16)",
        "",
        "| N | explorer | ms per env per decision | / nearest frontier |",
        "|---:|---|---:|---:|",
    ]
    for n in sizes:
        seconds = time_explorers(cfg, decision_tensordicts(cfg, n, periods), rounds)
        base = seconds["nearest_frontier"]
        for name, s in seconds.items():
            lines.append(f"| {n} | {name} | {s * 1e3 / n:.2f} | {s / base:.2f}x |")
    return "\n".join(lines)
