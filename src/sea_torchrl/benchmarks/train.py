"""``bench suite=train``: what a SAC training iteration costs, and where the time goes.

Rows, all measured in this process:

- collection through TorchRL's ``Collector`` (the SAC policy acting, SEA reward on), decisions/s with the
  completion nets on and off (the ``recipe=sac`` pipeline and its projected-map-only variant);
- learner updates/s (actor + critics + temperature + target update) at batch 64 and 256, against the same
  update with a naive encoder that embeds all 41 classes at full 128 x 128 resolution;
- bytes per stored transition in the replay buffer;
- the split of one iteration of the default ``recipe=sac`` (``frames_per_batch`` decisions, then
  ``utd x frames_per_batch`` updates, then logging) between collection, completion, updates and logging;
- the magnitude of each SEA reward term per period (mean and sd over one episode of every env, train
  houses) under random and nearest-frontier goals, with the config's ``reward.*``.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.collectors import Collector
from torchrl.objectives import SACLoss, SoftUpdate

from sea_torchrl.config import CompletionConfig, RunConfig
from sea_torchrl.runs import log_scalars, make_logger
from sea_torchrl.sac.buffer import STORED_KEYS, open_replay_buffer, transition_bytes
from sea_torchrl.sac.features import map_channels
from sea_torchrl.sac.loop import Learner, make_train_env
from sea_torchrl.sac.networks import make_actor_critic
from sea_torchrl.sac.policy_io import GOAL_SPEC
from sea_torchrl.sac.recipe import PolicyConfig, SACRecipe


def collection_rate(cfg: RunConfig, recipe: SACRecipe, batches: int) -> tuple[float, TensorDict]:
    """Decisions/s of the Collector over ``batches`` batches after one warm-up batch; the last batch."""
    learner = Learner(cfg, recipe)
    collector = Collector(
        lambda: make_train_env(cfg, cfg.seed),
        learner.policy,
        frames_per_batch=recipe.frames_per_batch,
        total_frames=recipe.frames_per_batch * (batches + 1),
    )
    it = iter(collector)
    next(it)  # compiles the kernels, allocates the maps
    start = time.perf_counter()
    for _ in range(batches):
        data = next(it)
    rate = recipe.frames_per_batch * batches / (time.perf_counter() - start)
    collector.shutdown()
    return rate, data.reshape(-1)


def random_batch(channels: int, grid: int, b: int) -> TensorDict:
    """A batch of ``b`` transitions with uniform features, for timing the learner."""

    def obs() -> dict:
        return {"features": torch.rand(b, channels, grid, grid), "pose_features": torch.rand(b, 4)}

    return TensorDict(
        {
            **obs(),
            "goal": torch.rand(b, 2) * 2 - 1,
            "next": {
                **obs(),
                "reward": torch.rand(b, 1),
                "done": torch.zeros(b, 1, dtype=torch.bool),
                "terminated": torch.zeros(b, 1, dtype=torch.bool),
            },
        },
        [b],
    )


def update_seconds(learner: Learner, batch: TensorDict, reps: int) -> float:
    learner.update(batch)  # warm-up
    start = time.perf_counter()
    for _ in range(reps):
        learner.update(batch)
    return (time.perf_counter() - start) / reps


class FullResolutionEncoder(nn.Module):
    """The naive baseline: an embedding of every cell's class at 128 x 128, then a conv stack."""

    def __init__(self, hidden: int, extra: int = 0) -> None:
        super().__init__()
        self.embed = nn.Embedding(41, 16)
        self.convs = nn.Sequential(
            nn.Conv2d(33, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.head = nn.Sequential(nn.Linear(64 * 8 * 8 + 4 + extra, hidden), nn.ReLU())

    def forward(self, maps: torch.Tensor, pose: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        lead = maps.shape[:-3]
        maps = maps.reshape(-1, *maps.shape[-3:])
        proj, cmplt, conf = maps[:, 0].long(), maps[:, 1].long(), maps[:, 2:3]
        x = torch.cat([self.embed(proj).permute(0, 3, 1, 2), self.embed(cmplt).permute(0, 3, 1, 2), conf], 1)
        flat = torch.cat(
            [self.convs(x), pose.reshape(-1, 4), *(e.reshape(-1, e.shape[-1]) for e in extra)], -1
        )
        return self.head(flat).reshape(*lead, -1)


def naive_update_seconds(hidden: int, b: int, reps: int, m: int) -> float:
    """One SAC update with :class:`FullResolutionEncoder` in the actor and the critics (same heads), on
    (b, 3, m, m) maps: m_proj and m_cmplt classes and m_conf."""

    actor, qvalue = make_actor_critic(84, 16, hidden, GOAL_SPEC)
    actor.module[0].module.encoder = FullResolutionEncoder(hidden)
    qvalue.module.encoder = FullResolutionEncoder(hidden, 2)
    maps = torch.cat([torch.randint(0, 41, (b, 2, m, m)).float(), torch.rand(b, 1, m, m)], 1)
    td = TensorDict(
        {
            "features": maps,
            "pose_features": torch.rand(b, 4),
            "goal": torch.rand(b, 2) * 2 - 1,
            "next": {
                "features": maps.clone(),
                "pose_features": torch.rand(b, 4),
                "reward": torch.rand(b, 1),
                "done": torch.zeros(b, 1, dtype=torch.bool),
                "terminated": torch.zeros(b, 1, dtype=torch.bool),
            },
        },
        [b],
    )
    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, action_spec=GOAL_SPEC)
    loss.make_value_estimator(gamma=0.95)
    target, opt = SoftUpdate(loss, eps=0.995), torch.optim.Adam(loss.parameters(), lr=3e-4)

    def step() -> None:
        out = loss(td)
        opt.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        opt.step()
        target.step()

    step()
    start = time.perf_counter()
    for _ in range(reps):
        step()
    return (time.perf_counter() - start) / reps


def reward_magnitudes(cfg: RunConfig) -> str:
    """Mean and sd of ``r_cover``, ``r_asc``, ``r_conf`` and ``reward`` per period over one episode of every
    env, under random and nearest-frontier goals (completion on, ``cfg.reward``)."""
    import math

    from sea_torchrl.envs import make_env
    from sea_torchrl.planning.frontier import NearestFrontier, RandomGoal

    on_cfg = replace(cfg, completion=CompletionConfig(enabled=True))
    keys = ("r_cover", "r_asc", "r_conf", "reward")
    periods = math.ceil(cfg.env.max_steps / cfg.planner.goal_period)
    lines = [
        f"SEA reward per period, {cfg.env.num_envs} envs x {periods} periods on {cfg.env.split} houses "
        f"(area_scale {cfg.reward.area_scale}, conf_mode {cfg.reward.conf_mode}): mean (sd)",
        "",
        "| goals | " + " | ".join(keys) + " |",
        "|---|" + "---:|" * len(keys),
    ]
    for name in ("random", "nearest_frontier"):
        env = make_env(on_cfg)
        res = env.base_env.scenes.resolution
        policy = RandomGoal(seed=cfg.seed) if name == "random" else NearestFrontier(res, seed=cfg.seed)
        td, rows = env.reset(), {k: [] for k in keys}
        for _ in range(periods):
            td = env.step(policy(td))["next"]
            for k in keys:
                rows[k].append(td[k][:, 0])
        cells = [
            f"{float(torch.stack(v).mean()):.3f} ({float(torch.stack(v).std()):.3f})" for v in rows.values()
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run(cfg: RunConfig, batches: int = 3) -> str:
    """The suite's markdown report (module docstring)."""
    recipe = SACRecipe()
    n = cfg.env.num_envs
    recipe = replace(recipe, frames_per_batch=max(n, recipe.frames_per_batch // n * n))
    on_cfg = replace(cfg, completion=CompletionConfig(enabled=True))
    off_cfg = replace(cfg, completion=CompletionConfig(enabled=False))
    off_recipe = replace(recipe, policy=PolicyConfig(use_cmplt=False, use_conf=False))
    rate_on, data = collection_rate(on_cfg, recipe, batches)
    rate_off, _ = collection_rate(off_cfg, off_recipe, batches)

    learner = Learner(on_cfg, recipe)
    p = recipe.policy
    channels, grid = map_channels(p.use_cmplt, p.use_conf), cfg.mapping.local_size // p.block
    upd = {b: update_seconds(learner, random_batch(channels, grid, b), 5) for b in (64, 256)}
    naive = naive_update_seconds(p.hidden, 64, 2, cfg.mapping.local_size)

    learner.features(data["next"])
    with tempfile.TemporaryDirectory() as folder:
        rb = open_replay_buffer(folder, recipe.frames_per_batch * 4, 64)
        rb.extend(data.select(*STORED_KEYS))
        per = transition_bytes(rb)
        logger = make_logger("csv", Path(folder), "bench", None)
        values = {f"train/{k}": 1.0 for k in range(12)}
        start = time.perf_counter()
        for step in range(20):
            log_scalars(logger, values, step)
        log_s = (time.perf_counter() - start) / 20

    f = recipe.frames_per_batch
    split = {
        "collection (sim, mapping, planner)": f / rate_off,
        "completion + confidence nets": max(0.0, f / rate_on - f / rate_off),
        "updates": f * recipe.optim.utd * upd[64],
        "logging": log_s,
    }
    total = sum(split.values())
    lines = [
        f"### SAC training (N = {n} envs, {cfg.mapping.local_size} x {cfg.mapping.local_size} local maps, "
        f"{torch.get_num_threads()} threads)",
        "",
        "| what | figure |",
        "|---|---:|",
        f"| collection, completion on (recipe=sac) | {rate_on:.1f} decisions/s |",
        f"| collection, completion off | {rate_off:.1f} decisions/s (on / off = {rate_on / rate_off:.2f}x) |",
        f"| learner update, batch 64 | {upd[64] * 1e3:.0f} ms ({1 / upd[64]:.1f} updates/s) |",
        f"| learner update, batch 256 | {upd[256] * 1e3:.0f} ms ({1 / upd[256]:.1f} updates/s) |",
        f"| naive full-resolution encoder, batch 64 | {naive * 1e3:.0f} ms "
        f"({naive / upd[64]:.0f}x the pooled one) |",
        f"| stored transition | {per / 1e3:.1f} kB |",
        "",
        f"One iteration of the default recipe ({f} decisions, {f * recipe.optim.utd:.0f} updates, batch 64):",
        "",
        "| part | seconds | share |",
        "|---|---:|---:|",
        *(f"| {k} | {v:.2f} | {v / total:.0%} |" for k, v in split.items()),
        "",
        reward_magnitudes(cfg),
    ]
    return "\n".join(lines)
