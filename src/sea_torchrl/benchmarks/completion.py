"""Map completion and confidence: network time per env per goal period, and the pipeline with completion on
vs off, the previous (v1) checkpoint measured in the same run (issue 15).

Two tables, each measured in one process:

- the nets of each preset on a batch of ``n`` local maps (one goal period's work for ``n`` envs:
  :class:`~sea_torchrl.transforms.map_completion.MapCompletion` and
  :class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation` run once per period), under
  ``torch.inference_mode``, fastest of ``repeats``, in ms per env per period. v1 presets run their two FCNs;
  v2 presets run eagerly (``forward_joint``), then with batch norm folded and channels-last weights
  (:meth:`~sea_torchrl.models.completion_v2.CompletionNetV2.fuse_`) on the pipeline's path (``infer``:
  class map and confidence, no full-size logits);
- :func:`~sea_torchrl.envs.make_env` stepped with random goals for ``periods`` goal periods: completion
  off; on with the v1 checkpoint (``assets/completion_v1.pt``) as before issue 15 (CovC / ASCC recounted
  over the full maps); the same with the incremental recount; on with the configured checkpoint
  (``completion.checkpoint``, "" = the shipped default). The rows alternate over ``rounds`` rounds and the
  fastest of each is kept, so a load that drifts during the run hits them alike.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import torch

from sea_torchrl.config import RunConfig

V1_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "completion_v1.pt"


def _nets(preset: str, seed: int):
    """The recipe's seeded pair of ``preset`` (global RNG untouched), in eval mode."""
    from sea_torchrl.completion.trainer import ModelConfig, make_nets

    return tuple(net.eval() for net in make_nets(ModelConfig(preset=preset), seed, "cpu"))


def _best_ms(fn, repeats: int, sync) -> float:
    best = math.inf
    with torch.inference_mode():
        for _ in range(repeats + 1):  # the first pass warms up allocators and kernels
            start = time.perf_counter()
            fn()
            sync()
            best = min(best, time.perf_counter() - start)
    return best * 1e3


def network_ms(preset: str, n: int, size: int, device: torch.device, repeats: int, seed: int = 0) -> dict:
    """ms of one completion + confidence pass on ``n`` random (n, size, size) maps, and parameter counts;
    for a v2 preset also ``fused_ms``, the fused net's pipeline pass (``infer``)."""
    import copy

    from sea_torchrl.models.resnet_fcn import count_parameters

    completion, confidence = _nets(preset, seed)
    completion = completion.to(device)
    gen = torch.Generator().manual_seed(seed)
    m_proj = torch.randint(0, 41, (n, size, size), generator=gen, dtype=torch.uint8).to(device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    out = {"completion_params": count_parameters(completion)}
    if getattr(confidence, "shares_trunk", False):
        out["ms"] = _best_ms(lambda: completion.forward_joint(m_proj), repeats, sync)
        fused = copy.deepcopy(completion).fuse_()
        out["fused_ms"] = _best_ms(lambda: fused.infer(m_proj), repeats, sync)
        out["confidence_params"] = count_parameters(completion.conf)
    else:
        confidence = confidence.to(device)
        out["ms"] = _best_ms(lambda: confidence(completion(m_proj), m_proj), repeats, sync)
        out["confidence_params"] = count_parameters(confidence)
    return out


def make_pipeline(cfg: RunConfig, n: int, full_recount: bool = False):
    """``make_env(cfg)`` at ``n`` envs; ``full_recount`` restores the pre-issue-15 CovC / ASCC recount."""
    from sea_torchrl.envs import make_env
    from sea_torchrl.transforms.completed_metrics import CompletedMapMetrics

    env = make_env(cfg, num_envs=n)
    if full_recount:
        for t in env.transform:
            if isinstance(t, CompletedMapMetrics):
                t.change_radius = None
                t.in_keys = []
    return env


def pipeline_steps_per_s(env, cfg: RunConfig, periods: int) -> float:
    """Low-level env-steps/s of ``env`` over ``periods`` goal periods of random goals after a fresh reset."""
    from sea_torchrl.planning.frontier import RandomGoal

    n = env.batch_size[0]
    policy = RandomGoal(seed=cfg.seed)
    td = env.step(policy(env.reset()))["next"]  # warm-up period
    start = time.perf_counter()
    for _ in range(periods):
        td = env.step(policy(td))["next"]
    if env.device.type == "cuda":
        torch.cuda.synchronize()
    return n * periods * cfg.planner.goal_period / (time.perf_counter() - start)


#: Presets timed by default (sscnav, a GPU net, by ``presets=``).
PRESETS_TIMED = ("unet8", "unet8_wide", "default")


def run(
    cfg: RunConfig,
    n: int = 16,
    periods: int = 3,
    repeats: int = 2,
    rounds: int = 2,
    presets: tuple[str, ...] = PRESETS_TIMED,
) -> str:
    """Markdown tables: network ms per env per goal period per preset, env-steps/s with completion off/on."""
    import os

    device = torch.device(cfg.device)
    size = cfg.mapping.local_size
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    lines = [
        f"Completion + confidence nets on {n} local maps of {size}x{size} (one goal period), "
        f"device={device}, torch threads={torch.get_num_threads()}, fastest of {repeats}, "
        f"load average {load:.1f} at start",
        "",
        "| preset | completion params | confidence params | ms per env per period | fused, pipeline pass |",
        "|---|---:|---:|---:|---:|",
    ]
    for preset in presets:
        r = network_ms(preset, n, size, device, repeats, cfg.seed)
        fused = f"{r['fused_ms'] / n:.1f}" if "fused_ms" in r else "-"
        lines.append(f"| {preset} | {r['completion_params']:,} | {r['confidence_params']:,} | "
                     f"{r['ms'] / n:.1f} | {fused} |")
    off_cfg = replace(cfg, completion=replace(cfg.completion, enabled=False))
    v1_cfg = replace(cfg, completion=replace(cfg.completion, enabled=True, checkpoint=str(V1_CHECKPOINT)))
    on_cfg = replace(cfg, completion=replace(cfg.completion, enabled=True))
    rows = {
        "off": (off_cfg, False),
        "on, v1 checkpoint, full recount (before issue 15)": (v1_cfg, True),
        "on, v1 checkpoint, incremental CovC / ASCC": (v1_cfg, False),
        f"on, {cfg.completion.checkpoint or 'shipped default'} (fused), incremental": (on_cfg, False),
    }
    envs = {k: make_pipeline(c, n, full) for k, (c, full) in rows.items()}
    best = dict.fromkeys(rows, 0.0)
    for _ in range(rounds):
        for k, env in envs.items():
            best[k] = max(best[k], pipeline_steps_per_s(env, rows[k][0], periods))
    for env in envs.values():
        env.close()
    lines += [
        "",
        f"make_env at N = {n}, random goals, {periods} goal periods of {cfg.planner.goal_period} steps after "
        f"one warm-up period, fastest of {rounds} alternating rounds",
        "",
        "| completion | low-level env-steps/s | vs off |",
        "|---|---:|---:|",
    ]
    off = best["off"]
    for k, v in best.items():
        lines.append(f"| {k} | {v:.0f} | {v / off:.2f}x |")
    return "\n".join(lines)
