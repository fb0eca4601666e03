"""``bench suite=gym_goal``: what the gymnasium face of the goal-level pipeline costs over the TorchRL env.

One table, every row measured in this process: decisions/s (goal periods per second, summed over the envs)
of :func:`~sea_torchrl.envs.make_env` stepped directly (``env.step(td.set("goal", g))["next"]``) and of
``sea_torchrl/SemanticExploration-v0`` on the same config, seeds and goals, through ``gymnasium.make`` at
N = 1 and ``gymnasium.make_vec`` at N = 16, completion off and on. The two are timed in alternation,
``rounds`` times, each round from fresh episodes (reset untimed, both envs reset to the same episodes:
:class:`~sea_torchrl.gym_goal.EpisodeStreams`) for ``periods`` decisions; the face's cost is the median
over rounds of its time over the TorchRL env's, minus 1, in wall time and in this process's CPU time (the
steadier of the two when other processes share the cores).
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

import gymnasium
import numpy as np
import torch

import sea_torchrl
from sea_torchrl.config import RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.gym_goal import EpisodeStreams


def _goals(seed: int, periods: int, n: int) -> np.ndarray:
    """(periods, n, 2) float32 uniform goals in [-1, 1]^2, the same for both faces."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (periods, n, 2)).astype(np.float32)


def _clock() -> np.ndarray:
    """(wall, CPU) seconds: the CPU time of this process (all its threads) is what the face adds, and it
    moves less than the wall time when other processes share the cores."""
    return np.array([time.perf_counter(), time.process_time()])


def _time_torchrl(env, goals: np.ndarray, seed: int) -> np.ndarray:
    # The episodes the face meets (env i: a lone env seeded seed + i), so that both do the same work.
    streams = EpisodeStreams(env.base_env)
    streams.seed([seed + i for i in range(env.batch_size[0])])
    env.set_seed(seed)
    td = env.reset(streams.draw(), set_state=True)
    start = _clock()
    for goal in goals:
        td = env.step(td.set("goal", torch.from_numpy(goal)))["next"]
    return _clock() - start


def _time_gym(env, goals: np.ndarray, seed: int, single: bool) -> np.ndarray:
    env.reset(seed=seed)
    start = _clock()
    for goal in goals:
        env.step(goal[0] if single else goal)
    return _clock() - start


def compare(cfg: RunConfig, n: int, periods: int, rounds: int) -> dict[str, float]:
    """Decisions/s (wall) of ``make_env(cfg, n)`` and of the gymnasium face (``make`` for n = 1, else
    ``make_vec``), and the face's cost: the median over ``rounds`` alternating rounds of ``periods``
    decisions of its time over the TorchRL env's, minus 1, in wall time and in CPU time."""
    torchrl_env = make_env(cfg, num_envs=n)
    if n == 1:
        face = gymnasium.make(sea_torchrl.GOAL_ENV_ID, config=cfg)
    else:
        face = gymnasium.make_vec(sea_torchrl.GOAL_ENV_ID, num_envs=n, config=cfg)
    warm = _goals(cfg.seed, 1, n)  # first period: allocations, kernel loads
    _time_torchrl(torchrl_env, warm, cfg.seed)
    _time_gym(face, warm, cfg.seed, n == 1)
    torchrl, gym = [], []
    for r in range(rounds):
        goals = _goals(cfg.seed + 1 + r, periods, n)
        torchrl.append(_time_torchrl(torchrl_env, goals, cfg.seed + r))
        gym.append(_time_gym(face, goals, cfg.seed + r, n == 1))
    ratios = np.stack(gym) / np.stack(torchrl)  # (rounds, 2): wall, CPU
    decisions = n * periods * rounds
    return {
        "torchrl": decisions / float(np.stack(torchrl)[:, 0].sum()),
        "gym": decisions / float(np.stack(gym)[:, 0].sum()),
        "cost_wall": float(np.median(ratios[:, 0])) - 1.0,
        "cost_cpu": float(np.median(ratios[:, 1])) - 1.0,
    }


def run(cfg: RunConfig, sizes: tuple[int, ...] = (1, 16), periods: int = 4, rounds: int = 3) -> str:
    """The markdown table: decisions/s of both faces and the face's cost, per completion setting and N."""
    episode = cfg.env.max_steps // cfg.planner.goal_period
    if periods > episode:
        raise ValueError(f"periods must be <= the goal periods of an episode ({episode}); got {periods}")
    load = os.getloadavg()[0]
    lines = [
        f"Gymnasium face vs the TorchRL env (make_env), {periods} goal periods x {rounds} alternating rounds "
        f"per row, device={cfg.device}, torch threads={torch.get_num_threads()}, load average (1 min) "
        f"{load:.2f} at the start",
        "",
        "| completion | N | TorchRL decisions/s | gymnasium decisions/s | face cost, wall | face cost, CPU |",
        "|---|---|---|---|---|---|",
    ]
    for completion in (False, True):
        run_cfg = replace(cfg, completion=replace(cfg.completion, enabled=completion))
        for n in sizes:
            row = compare(run_cfg, n, periods, rounds)
            lines.append(
                f"| {'on' if completion else 'off'} | {n} | {row['torchrl']:.2f} | {row['gym']:.2f} | "
                f"{100 * row['cost_wall']:+.1f} % | {100 * row['cost_cpu']:+.1f} % |"
            )
    lines.append("")
    lines.append(f"load average (1 min) at the end {os.getloadavg()[0]:.2f}")
    return "\n".join(lines)
