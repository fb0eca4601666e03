"""The SAC recipe's training loop: TorchRL's Collector, replay buffer, SACLoss and SoftUpdate, on one screen.

:func:`run` reads top to bottom, as TorchRL's sota SAC does, each phase timed::

    resume     state.pt (networks, optimisers, temperature, RNG, counters, buffer position) if there is one
    for batch in Collector(make_env + completion + SEAReward, features -> actor):
        features   pooled maps of the next observations (the policy pooled the current ones)
        extend     the stored keys into the memmap replay buffer (uint8 features)
        update     utd x decisions SACLoss updates (actor, critics, temperature) + SoftUpdate
        log        losses, alpha, entropy, each reward term, decisions/s, updates/s; episode returns
        checkpoint every checkpoint_every decisions, atomically
    evaluate   the frozen actor and random goals on the same val episodes (sea_torchrl.evaluate)
    report     policy.pt, learning_curve.png, metrics.json, report.md

**Resume.** Rerunning the command on the same ``out_dir`` continues from the last ``state.pt`` (it says so,
and from which decision): the networks, optimisers and temperature, torch's global RNG (the TanhNormal
samples and the random warm-up draw from it), the sampler's generator, the decision and update counters,
the episode history and the replay buffer's length and cursor (its memmap files stay in
``out_dir/buffer``). Episodes in flight at the kill are lost: the env restarts fresh episodes, seeded with
``seed + decisions``. A finished run rerun prints its result and exits; a state of another config is
refused, naming the keys that differ.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.envs import ExcludeTransform, RewardSum, TransformedEnv
from torchrl.objectives import SACLoss, SoftUpdate
from tqdm import tqdm

from sea_torchrl.config import RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.runs import (
    STATE_FILE,
    StopAfter,
    Timings,
    fingerprint,
    load_checkpoint,
    log_scalars,
    make_logger,
    save_checkpoint,
)
from sea_torchrl.sac.buffer import STORED_KEYS, buffer_position, open_replay_buffer, transition_bytes
from sea_torchrl.sac.collectors import close_collector, collect_batches, make_collector, update_weights
from sea_torchrl.sac.features import map_channels
from sea_torchrl.sac.networks import make_actor_critic
from sea_torchrl.sac.policy_io import GOAL_SPEC, make_policy_modules
from sea_torchrl.sac.recipe import SACRecipe

#: Config keys of this recipe that do not change what training computes (ignored when resuming, with
#: :data:`~sea_torchrl.runs.RUN_LOCATION_KEYS`): the final evaluation's size and baselines, and which Ray
#: cluster the workers run on.
NON_RESULT_KEYS = ("recipe.eval_episodes", "recipe.eval_baselines", "recipe.collector.ray_address")
#: Per-episode values kept in the history (and in the learning curve).
EPISODE_KEYS = ("covp", "ascp", "covc", "ascc")
#: The reward's terms, logged per batch.
TERMS = ("r_cover", "r_asc", "r_conf")


def make_train_env(cfg: RunConfig, seed: int) -> TransformedEnv:
    """:func:`~sea_torchrl.envs.make_env` for collection: the camera images dropped at the outer level (the
    policy never reads them: 80 kB less per decision), and ``episode_reward`` summed per episode."""
    env = make_env(replace(cfg, seed=seed))
    env.append_transform(ExcludeTransform("depth", "semantic"))
    env.append_transform(RewardSum())
    return env


class Learner:
    """The networks, ``SACLoss``, its optimiser and the target updater, on ``recipe.device``; one
    :meth:`update` per batch."""

    def __init__(self, cfg: RunConfig, recipe: SACRecipe) -> None:
        p, o = recipe.policy, recipe.optim
        m = cfg.mapping.local_size
        self.features, self.actor = make_policy_modules(p, m)
        _, qvalue = make_actor_critic(
            map_channels(p.use_cmplt, p.use_conf), m // p.block, p.hidden, GOAL_SPEC
        )
        self.policy = TensorDictSequential(self.features, self.actor)
        self.loss = SACLoss(
            self.actor,
            qvalue,
            num_qvalue_nets=2,
            action_spec=GOAL_SPEC,
            alpha_init=o.alpha_init,
            target_entropy="auto",
        )
        self.loss.make_value_estimator(gamma=o.gamma)
        self.loss.to(recipe.device)  # a no-op on the CPU
        self.target = SoftUpdate(self.loss, eps=1.0 - o.tau)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=o.lr, weight_decay=o.weight_decay)
        self.max_grad_norm = o.max_grad_norm

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step of actor, critics and temperature, then the target critics' soft update."""
        out = self.loss(batch)
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        if self.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.max_grad_norm)
        self.optimizer.step()
        self.target.step()
        return {
            k: float(out[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
        }

    def state_dict(self) -> dict[str, Any]:
        return {"loss": self.loss.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])


def updates_due(decisions: int, recipe: SACRecipe) -> int:
    """Updates that should have run after ``decisions``: ``utd`` per decision past the random warm-up.

    Examples:
        >>> from sea_torchrl.sac.recipe import OptimConfig
        >>> updates_due(400, SACRecipe(init_random_frames=320, optim=OptimConfig(utd=0.5)))
        40
    """
    return int(max(0, decisions - recipe.init_random_frames) * recipe.optim.utd)


def episode_rows(data: TensorDictBase, decisions: int, random: bool) -> list[dict[str, float]]:
    """One row per episode that ended in ``data`` (a flat batch of transitions): its return and metrics."""
    done = data["next", "done"].reshape(-1)
    rows = []
    for i in torch.nonzero(done).flatten().tolist():
        row = {"decisions": decisions, "random": random, "return": float(data["next", "episode_reward"][i])}
        row.update({k: float(data["next", k][i]) for k in EPISODE_KEYS if ("next", k) in data.keys(True)})
        rows.append(row)
    return rows


def collect_and_learn(cfg: RunConfig, recipe: SACRecipe, out: Path, timings: Timings) -> dict[str, Any]:
    """Collect and learn until ``recipe.total_frames`` decisions (resuming ``state.pt``).

    Returns the counters, the episode history, the trained actor and the logger."""
    config = {**asdict(cfg), "recipe": asdict(recipe), "out_dir": str(out)}
    fp = fingerprint(config, NON_RESULT_KEYS)
    state_path = out / STATE_FILE
    saved = load_checkpoint(state_path, fp) if state_path.exists() else None
    counters = saved["counters"] if saved else {"decisions": 0, "updates": 0, "wall_s": 0.0, "done": False}
    history = saved["history"] if saved else []
    torch.manual_seed(cfg.seed)  # the TanhNormal samples and the random warm-up draw from the global RNG
    learner = Learner(cfg, recipe)
    if counters["done"]:  # trained; the evaluation or the report was interrupted
        learner.load_state_dict(saved["learner"])
        return {
            **counters,
            "history": history,
            "resumed": True,
            "actor": learner.actor.cpu(),
            "transition_bytes": saved["transition_bytes"],
            "logger": make_logger(recipe.logger, out, "sac", None),
        }
    sampler = torch.Generator().manual_seed(cfg.seed + 1)
    if saved:
        learner.load_state_dict(saved["learner"])
        torch.set_rng_state(saved["rng"])
        sampler.set_state(saved["sampler"])
        print(f"resumed {out} from decision {counters['decisions']} of {recipe.total_frames}")
    rb = open_replay_buffer(
        out / "buffer",
        recipe.capacity,
        recipe.optim.batch_size,
        sampler,
        resume=saved["buffer"] if saved else None,
    )
    decisions, updates = counters["decisions"], counters["updates"]
    # The collecting policy: the learner's own modules, or a copy on the envs' device for a learner elsewhere
    # (recipe.device=cuda), refreshed after every batch of updates.
    same = torch.device(recipe.device) == torch.device(cfg.device)
    acting = learner.policy if same else copy.deepcopy(learner.policy).to(cfg.device)
    collector = make_collector(cfg, recipe, acting, decisions)
    logger = make_logger(recipe.logger, out, "sac", decisions if saved else None)
    stop = StopAfter(recipe.stop_after)
    bar = tqdm(
        total=recipe.total_frames,
        initial=decisions,
        desc="sac: collect + learn",
        unit="decision",
        disable=not recipe.progress,
    )

    def save(done: bool = False) -> None:
        counters.update(decisions=decisions, updates=updates, done=done)
        save_checkpoint(
            state_path,
            {
                "counters": dict(counters),
                "history": history,
                "learner": learner.state_dict(),
                "rng": torch.get_rng_state(),
                "sampler": sampler.get_state(),
                "buffer": buffer_position(rb),
                "transition_bytes": transition_bytes(rb) if len(rb) else 0,
            },
            fp,
        )

    start, last_ckpt, batches = time.perf_counter(), decisions, 0
    wall0 = counters["wall_s"]
    iterator = collect_batches(collector)
    try:
        while decisions < recipe.total_frames:
            with timings("collect"):
                data = next(iterator).reshape(-1)
            with timings("features"):
                learner.features(data["next"])
            random = decisions < recipe.init_random_frames
            decisions += data.numel()
            with timings("extend"):
                rb.extend(data.select(*STORED_KEYS))
            ended = episode_rows(data, decisions, random)
            history.extend(ended)
            losses = []
            with timings("update"):
                while updates < updates_due(decisions, recipe):
                    losses.append(learner.update(rb.sample().to(recipe.device)))
                    updates += 1
                if not same and losses:
                    acting.load_state_dict(learner.policy.state_dict())
                update_weights(collector)
            batches += 1
            wall = wall0 + time.perf_counter() - start
            counters["wall_s"] = wall
            with timings("log"):
                if batches % recipe.log_every == 0:
                    values = (
                        {f"train/{k}": sum(x[k] for x in losses) / len(losses) for k in losses[0]}
                        if losses
                        else {}
                    )
                    values.update({f"reward/{k}": float(data["next", k].mean()) for k in TERMS})
                    values.update(
                        {
                            "speed/decisions_per_s": decisions / max(wall, 1e-9),
                            "speed/updates_per_s": updates / max(wall, 1e-9),
                        }
                    )
                    log_scalars(logger, values, decisions)
                for row in ended:  # every episode is logged, whatever log_every
                    episode = {f"episode/{k}": row[k] for k in ("return", *EPISODE_KEYS) if k in row}
                    log_scalars(logger, episode, decisions)
                last = f"{history[-1]['return']:.2f}" if history else "none yet"
                bar.update(data.numel())
                bar.set_postfix_str(f"{decisions / max(wall, 1e-9):.1f} dec/s, last return {last}")
            if decisions - last_ckpt >= recipe.checkpoint_every or decisions >= recipe.total_frames:
                with timings("checkpoint"):
                    save()
                last_ckpt = decisions
            stop.step(data.numel())
    finally:
        bar.close()
        close_collector(collector)
    save(done=True)
    return {
        **counters,
        "history": history,
        "resumed": saved is not None,
        "actor": learner.actor.cpu(),
        "transition_bytes": transition_bytes(rb),
        "logger": logger,
    }
