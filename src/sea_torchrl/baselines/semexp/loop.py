"""``recipe=semexp``'s training loop: TorchRL's Collector, GAE and ClipPPOLoss, on one screen.

::

    resume     state.pt (networks, optimiser, RNGs, counters, episode history) if there is one
    for rollout in Collector(make_semexp_env, policy), env.num_envs x rollout decisions each:
        advantage  GAE over each env's rollout (bootstrapped at truncation, cut at termination)
        update     epochs x minibatches ClipPPOLoss steps (Adam, gradient norm clip)
        log        losses, reward, decisions/s; every finished episode's CovP, ASCP and return
        checkpoint every checkpoint_every rollouts, atomically

**Resume.** PPO is on-policy, so a rollout boundary is a complete state: rerunning the command on the same
``out_dir`` reloads the networks, the optimiser, torch's global RNG (the goal samples) and the minibatch
generator, the counters and the episode history, then starts a collector whose envs are seeded
``seed + decisions``. With ``rollout`` = the episode's goal periods (20, the default), every rollout is
whole episodes, so nothing in flight is lost.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import ExcludeTransform, RewardSum, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm import tqdm

from sea_torchrl.baselines.semexp.networks import make_actor_value
from sea_torchrl.baselines.semexp.observation import CHANNELS, ExploredAreaReward, SemExpMaps
from sea_torchrl.baselines.semexp.recipe import PPOConfig, SemExpRecipe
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

#: Config keys of this recipe that do not change what training computes (see runs.RUN_LOCATION_KEYS).
NON_RESULT_KEYS = ("recipe.eval_episodes",)
#: Per-episode values kept in the history (and logged as episode/<key>).
EPISODE_KEYS = ("covp", "ascp", "covc", "ascc")
#: The loss terms summed into one objective.
LOSS_TERMS = ("loss_objective", "loss_critic", "loss_entropy")


def add_semexp_observation(env: TransformedEnv, cfg: RunConfig, grid: int) -> TransformedEnv:
    """Append :class:`SemExpMaps` to a :func:`~sea_torchrl.envs.make_env` pipeline (in place; returned)."""
    env.append_transform(SemExpMaps(grid, cfg.mapping.local_size))
    return env


def make_semexp_env(cfg: RunConfig, recipe: SemExpRecipe, seed: int) -> TransformedEnv:
    """The training env: :func:`~sea_torchrl.envs.make_env`, SemExp's observation and reward, the camera
    images dropped, and ``episode_reward`` summed per episode."""
    env = add_semexp_observation(make_env(replace(cfg, seed=seed)), cfg, recipe.policy.grid)
    env.append_transform(ExploredAreaReward(recipe.area_coeff))
    env.append_transform(ExcludeTransform("depth", "semantic"))
    env.append_transform(RewardSum())
    return env


def make_advantage(value: Any, o: PPOConfig) -> GAE:
    """TorchRL's ``GAE`` with the recipe's gamma and lambda over ``value`` (writes ``advantage`` and
    ``value_target``; time is the last batch dimension)."""
    return GAE(gamma=o.gamma, lmbda=o.lmbda, value_network=value, average_gae=False)


class Learner:
    """The actor-value networks, ``ClipPPOLoss``, ``GAE`` and Adam; :meth:`update` per rollout, on the envs
    of :meth:`make_env`. A recipe that changes the reward subclasses it (``recipe=impact``)."""

    #: The reward term logged as ``reward/<key>`` (the mean reward of a rollout's decisions).
    REWARD_LOG = "r_explore"

    def __init__(self, recipe: SemExpRecipe) -> None:
        self.recipe = recipe
        p, o = recipe.policy, recipe.optim
        self.model = make_actor_value(CHANNELS, p.grid, p.hidden)
        self.policy = self.model.get_policy_operator()
        self.value = self.model.get_value_operator()
        self.advantage = make_advantage(self.value, o)
        self.loss = ClipPPOLoss(
            self.policy,
            self.value,
            clip_epsilon=o.clip,
            entropy_coeff=o.entropy_coeff,
            critic_coeff=o.critic_coeff,
            loss_critic_type="l2",
            normalize_advantage=True,  # as SemExp's PPO: advantages standardised per update
            clip_value=True,  # SemExp's clipped value loss, at the same clip
        )
        self.loss.set_keys(action="goal", sample_log_prob="goal_log_prob")
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=o.lr, eps=o.eps)
        self.o = o

    def make_env(self, cfg: RunConfig, seed: int) -> TransformedEnv:
        """The training env of the collector (:func:`make_semexp_env`)."""
        return make_semexp_env(cfg, self.recipe, seed)

    def update(self, rollout: TensorDictBase, generator: torch.Generator) -> list[dict[str, float]]:
        """GAE over ``rollout`` (N, T), then ``epochs`` passes of ``minibatches`` ClipPPOLoss steps."""
        with torch.no_grad():
            self.advantage(rollout)
        flat = rollout.reshape(-1)
        losses = []
        for _ in range(self.o.epochs):
            order = torch.randperm(flat.numel(), generator=generator)
            for index in order.chunk(self.o.minibatches):
                out = self.loss(flat[index])
                total = sum(out[k] for k in LOSS_TERMS)
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                if self.o.max_grad_norm:
                    torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.o.max_grad_norm)
                self.optimizer.step()
                losses.append({k: float(out[k].detach()) for k in (*LOSS_TERMS, "entropy")})
        return losses

    def state_dict(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])


def episode_rows(data: TensorDictBase, decisions: int) -> list[dict[str, float]]:
    """One row per episode that ended in ``data`` (flat transitions): decisions so far, return, metrics."""
    done = data["next", "done"].reshape(-1)
    rows = []
    for i in torch.nonzero(done).flatten().tolist():
        row = {"decisions": decisions, "return": float(data["next", "episode_reward"][i])}
        row.update({k: float(data["next", k][i]) for k in EPISODE_KEYS if ("next", k) in data.keys(True)})
        rows.append(row)
    return rows


def collect_and_learn(cfg: RunConfig, recipe: SemExpRecipe, out: Path, timings: Timings,
                      learner_cls: type[Learner] = Learner) -> dict[str, Any]:
    """PPO until ``recipe.total_frames`` decisions (resuming ``state.pt``) with a ``learner_cls`` learner;
    counters, history, the model."""
    config = {**asdict(cfg), "recipe": asdict(recipe), "out_dir": str(out)}
    fp = fingerprint(config, NON_RESULT_KEYS)
    state_path = out / STATE_FILE
    saved = load_checkpoint(state_path, fp) if state_path.exists() else None
    counters = saved["counters"] if saved else {"decisions": 0, "updates": 0, "wall_s": 0.0, "done": False}
    history = saved["history"] if saved else []
    torch.manual_seed(cfg.seed)  # network init and the goal samples draw from the global RNG
    learner = learner_cls(recipe)
    generator = torch.Generator().manual_seed(cfg.seed + 1)  # minibatch order
    logger = make_logger(recipe.logger, out, recipe.name, counters["decisions"] if saved else None)
    if saved:
        learner.load_state_dict(saved["learner"])
        torch.set_rng_state(saved["rng"])
        generator.set_state(saved["generator"])
        if not counters["done"]:
            print(f"resumed {out} from decision {counters['decisions']} of {recipe.total_frames}")
    if counters["done"]:
        return {**counters, "history": history, "model": learner.model, "logger": logger}

    def save(done: bool = False) -> None:
        counters.update(decisions=decisions, updates=updates, done=done)
        save_checkpoint(state_path, {"counters": dict(counters), "history": history,
                                     "learner": learner.state_dict(), "rng": torch.get_rng_state(),
                                     "generator": generator.get_state()}, fp)

    decisions, updates = counters["decisions"], counters["updates"]
    seed = cfg.seed + decisions
    collector = Collector(lambda: learner.make_env(cfg, seed), learner.policy,
                          frames_per_batch=recipe.frames_per_batch(cfg.env.num_envs),
                          total_frames=recipe.total_frames - decisions, device=cfg.device)
    collector.set_seed(seed)
    stop = StopAfter(recipe.stop_after)
    bar = tqdm(total=recipe.total_frames, initial=decisions, desc=f"{recipe.name}: collect + learn",
               unit="decision", disable=not recipe.progress)
    start, wall0, rollouts = time.perf_counter(), counters["wall_s"], 0
    try:
        iterator = iter(collector)
        while decisions < recipe.total_frames:
            with timings("collect"):
                data = next(iterator)  # (N, T): each env's rollout, time last
            decisions += data.numel()
            ended = episode_rows(data.reshape(-1), decisions)
            history.extend(ended)
            with timings("update"):
                losses = learner.update(data, generator)
                updates += len(losses)
            rollouts += 1
            counters["wall_s"] = wall = wall0 + time.perf_counter() - start
            with timings("log"):
                if rollouts % recipe.log_every == 0:
                    values = {f"train/{k}": sum(x[k] for x in losses) / len(losses) for k in losses[0]}
                    values[f"reward/{learner.REWARD_LOG}"] = float(data["next", "reward"].mean())
                    values["speed/decisions_per_s"] = decisions / max(wall, 1e-9)
                    log_scalars(logger, values, decisions)
                for row in ended:
                    episode = {f"episode/{k}": row[k] for k in ("return", *EPISODE_KEYS) if k in row}
                    log_scalars(logger, episode, decisions)
                bar.update(data.numel())
            if rollouts % recipe.checkpoint_every == 0 or decisions >= recipe.total_frames:
                with timings("checkpoint"):
                    save()
            stop.step(data.numel())
    finally:
        bar.close()
        collector.shutdown()
    save(done=True)
    return {**counters, "history": history, "model": learner.model, "logger": logger}
