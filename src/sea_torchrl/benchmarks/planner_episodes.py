"""The planner inside real episodes: what the distance fields of the
:class:`~sea_torchrl.planning.controller.FMMController` cost per low-level step against SemExp's scikit-fmm
solve at every step, and the low-level pipeline's throughput.

Each configuration runs ``periods`` goal periods of nearest-frontier episodes through
:func:`~sea_torchrl.envs.make_env` (sim + render + mapping + metrics + controller). The controller's calls
are timed as they happen, and so are its ``fmm_distance`` calls (the planner: cold solves for new goals, warm
re-solves after new obstacles); after each call the maps it planned on (its inflated free space and goal set)
are recorded. The baseline then solves every recorded map with ``skfmm.distance(..., order=1)``, one call per
env and step, cold, as SemExp's planner does. "speed-up" compares distance fields with distance fields;
"controller speed-up" charges ours the whole controller (inflation, collision map, waypoint search) against
the same scikit-fmm calls alone. "torch ops" runs the same episodes with ``backend="torch"`` (no compiled
CPU kernel in any stage), in the same process. The error column checks that the fields the controller plans
on (warm re-solves included) are exact: its field against scikit-fmm on the map that field was solved for,
on the cells both reach.
"""

from __future__ import annotations

import importlib.util
import time
from dataclasses import replace

import numpy as np
import torch

from sea_torchrl.benchmarks.fmm import skfmm_distance
from sea_torchrl.config import RunConfig
from sea_torchrl.planning import controller as controller_module


def _record_controller(controller) -> dict:
    """Wrap ``controller.forward`` to time each call and keep the maps each call planned on, and the
    controller's ``fmm_distance`` to time its distance fields alone."""
    log = {"seconds": 0.0, "fmm_seconds": 0.0, "record_seconds": 0.0, "calls": 0, "free": [], "goal": [],
           "field": [], "plan_free": []}
    forward = controller.forward
    solve = controller_module.fmm_distance

    def timed_solve(*args, **kwargs):
        start = time.perf_counter()
        out = solve(*args, **kwargs)
        if out.device.type == "cuda":
            torch.cuda.synchronize()
        log["fmm_seconds"] += time.perf_counter() - start
        return out

    def timed(td):
        start = time.perf_counter()
        out = forward(td)
        if td.device is not None and td.device.type == "cuda":
            torch.cuda.synchronize()
        timed_end = time.perf_counter()
        log["seconds"] += timed_end - start
        log["calls"] += 1
        s = controller.state
        for key, grid in (("free", s.free), ("goal", s.goal_mask), ("field", s.field),
                          ("plan_free", s.plan_free)):
            log[key].append(grid.cpu().clone())
        log["record_seconds"] += time.perf_counter() - timed_end  # not the pipeline's: taken off below
        return out

    controller.forward = timed
    controller_module.fmm_distance = timed_solve  # restored by measure()
    return log


def measure(cfg: RunConfig, n: int, periods: int) -> dict:
    """Controller and pipeline timings over ``periods`` goal periods of ``n`` nearest-frontier episodes."""
    from torchrl.envs.transforms import ClosedLoopMultiAction

    from sea_torchrl.envs import make_env
    from sea_torchrl.planning.frontier import NearestFrontier

    run_cfg = replace(cfg, env=replace(cfg.env, num_scenes=max(cfg.env.num_scenes, 1)))
    env = make_env(run_cfg, num_envs=n)
    loop = next(t for t in env.transform.transforms if isinstance(t, ClosedLoopMultiAction))
    policy = NearestFrontier(env.base_env.scenes.resolution, agent_radius=cfg.env.house.agent_radius,
                             seed=cfg.seed, backend=cfg.backend)
    td = env.reset()
    solve = controller_module.fmm_distance
    log = _record_controller(loop.controller)
    env_seconds = policy_seconds = 0.0
    try:
        for _ in range(periods):
            start = time.perf_counter()
            td = policy(td)
            mid = time.perf_counter()
            td = env.step(td)["next"]
            end = time.perf_counter()
            policy_seconds += mid - start
            env_seconds += end - mid
    finally:
        controller_module.fmm_distance = solve
    steps = log["calls"]
    return {
        "planner_ms_per_step": 1e3 * log["fmm_seconds"] / steps,
        "controller_ms_per_step": 1e3 * log["seconds"] / steps,
        "pipeline_env_steps_per_s": n * steps / (env_seconds - log["record_seconds"]),
        "policy_ms_per_period": 1e3 * policy_seconds / periods,
        "solves": loop.controller.stats["solves"],
        "steps": steps,
        "log": log,
    }


def _skfmm_per_step(log: dict, repeats: int) -> tuple[float, float]:
    """SemExp's cost: ms per step of one cold scikit-fmm solve per env on each recorded map (fastest of
    ``repeats`` passes); and the max relative error of the controller's fields against scikit-fmm."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for free, goal in zip(log["free"], log["goal"], strict=True):
            skfmm_distance(free, goal)
        best = min(best, time.perf_counter() - start)
    err = 0.0
    for field, free, goal in zip(log["field"], log["plan_free"], log["goal"], strict=True):
        ref = skfmm_distance(free, goal)
        ours = field.numpy()
        both = np.isfinite(ref) & np.isfinite(ours)
        rel = np.abs(ours[both] - ref[both]) / np.maximum(ref[both], 1.0)
        err = max(err, float(np.max(rel, initial=0.0)))
    return 1e3 * best / len(log["free"]), err


def run(cfg: RunConfig, sizes: tuple[int, ...] = (16, 64), periods: int = 4, repeats: int = 2) -> str:
    """Markdown table: the controller's ms per low-level step vs scikit-fmm at every step, and the whole
    low-level pipeline's env-steps/s, at each N in ``sizes``."""
    have_skfmm = importlib.util.find_spec("skfmm") is not None
    lines = [
        f"Planner in nearest-frontier episodes of {cfg.env.split}: {periods} goal periods of "
        f"{cfg.planner.goal_period} steps from reset, replan_interval={cfg.planner.replan_interval}, "
        f"device={cfg.device}, backend={cfg.backend}, torch threads={torch.get_num_threads()}"
        + ("" if have_skfmm else "; scikit-fmm is not installed: no comparison"),
        "",
        "| N | planner ms/step | scikit-fmm every step ms/step | speed-up | max rel. error | "
        "fmm_distance calls / step | whole controller ms/step | controller speed-up | "
        "pipeline env-steps/s | torch ops env-steps/s | vs torch ops | explorer ms/period |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in sizes:
        m = measure(cfg, n, periods)
        ops = measure(replace(cfg, backend="torch"), n, periods)["pipeline_env_steps_per_s"]
        if have_skfmm:
            ref, err = _skfmm_per_step(m["log"], repeats)
            ref_cell, err_cell = f"{ref:.1f}", f"{err:.1e}"
            ratio = f"{ref / m['planner_ms_per_step']:.2f}x"
            whole = f"{ref / m['controller_ms_per_step']:.2f}x"
        else:
            ratio = whole = ref_cell = err_cell = "n/a"
        lines.append(
            f"| {n} | {m['planner_ms_per_step']:.2f} | {ref_cell} | {ratio} | {err_cell} | "
            f"{m['solves'] / m['steps']:.2f} | {m['controller_ms_per_step']:.2f} | {whole} | "
            f"{m['pipeline_env_steps_per_s']:.0f} | {ops:.0f} | {m['pipeline_env_steps_per_s'] / ops:.2f}x | "
            f"{m['policy_ms_per_period']:.1f} |"
        )
    return "\n".join(lines)
