"""Gymnasium faces of the goal-level pipeline: SEA's local maps in, a long-term goal out (numpy in and out).

Registered on ``import sea_torchrl`` as ``sea_torchrl/SemanticExploration-v0``::

    import gymnasium, sea_torchrl
    env = gymnasium.make("sea_torchrl/SemanticExploration-v0")                 # one agent
    envs = gymnasium.make_vec("sea_torchrl/SemanticExploration-v0", num_envs=8)  # one batched make_env

Both wrap :func:`~sea_torchrl.envs.make_env`, so every number is the TorchRL pipeline's own: one ``step``
is one goal period (the FMM controller runs the low-level steps inside), the reward is
:class:`~sea_torchrl.transforms.SEAReward`'s. A vector env of ``K`` is one batched pipeline, not ``K``
copies; its env ``i`` meets the episodes of a lone env seeded ``seed + i`` (:class:`EpisodeStreams`).
``docs/gymnasium.md`` has the spaces, the reward and a third-party learner.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import TransformedEnv

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.config import EnvConfig, RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.geometry import goal_to_cell
from sea_torchrl.sim.env import EPISODE_SEED_STREAM, IndoorExplorationEnv
from sea_torchrl.sim.gym import pose_space
from sea_torchrl.sim.motion import NavigableSampler
from sea_torchrl.sim.scene import Scene
from sea_torchrl.transforms import full_maps
from sea_torchrl.transforms.sea_reward import TERMS

#: Metrics in ``info`` (m^2): projected-map coverage and accurate coverage, and with completion the
#: completed map's.
PROJECTED_METRICS: tuple[str, ...] = ("covp", "ascp")
COMPLETED_METRICS: tuple[str, ...] = ("covc", "ascc")


def as_run_config(config: RunConfig | EnvConfig | None) -> RunConfig:
    """``config`` as a :class:`RunConfig`: an :class:`EnvConfig` is the env part of the defaults."""
    if config is None:
        return RunConfig()
    if isinstance(config, RunConfig):
        return config
    if isinstance(config, EnvConfig):
        return RunConfig(env=config)
    raise TypeError(f"config must be a RunConfig, an EnvConfig or None; got {type(config).__name__}")


def _check_scenes(scenes: Sequence[Scene] | None) -> None:
    if scenes is None:
        return
    if isinstance(scenes, Scene | str) or not isinstance(scenes, Sequence) or not scenes:
        raise TypeError(f"scenes must be a non-empty list of Scene or None; got {type(scenes).__name__}")
    bad = [type(s).__name__ for s in scenes if not isinstance(s, Scene)]
    if bad:
        raise TypeError(f"scenes must hold Scene objects only; got {', '.join(sorted(set(bad)))}")


def goal_spaces(env: TransformedEnv, completion: bool) -> tuple[spaces.Dict, spaces.Box]:
    """The single env's observation and action spaces for a :func:`~sea_torchrl.envs.make_env` pipeline.

    Observation (``M`` = ``mapping.local_size``): ``m_proj`` (M, M) uint8 classes, 0 = unknown;
    ``m_cmplt`` (M, M) uint8 and ``m_conf`` (M, M) float32 in [0, 1] with completion; ``agent_local_cell``
    (2,) int64 ``(row, col)`` on the local map; ``pose`` (3,) float32 ``x, y`` metres, ``theta`` radians
    (world frame). Action: ``goal`` (2,) float32 in [-1, 1]^2 on the local map (the geometry module's
    convention: ``goal[0]`` along columns / world x).
    """
    m = env.transform[0].local_size
    labels = spaces.Box(0, NUM_CLASSES - 1, (m, m), np.uint8)
    obs: dict[str, spaces.Space] = {"m_proj": labels}
    if completion:
        obs["m_cmplt"] = spaces.Box(0, NUM_CLASSES - 1, (m, m), np.uint8)
        obs["m_conf"] = spaces.Box(0.0, 1.0, (m, m), np.float32)
    obs["agent_local_cell"] = spaces.Box(0, m - 1, (2,), np.int64)
    obs["pose"] = pose_space(env.base_env.scenes)
    return spaces.Dict(obs), spaces.Box(-1.0, 1.0, (2,), np.float32)


class EpisodeStreams:
    """Each env's own stream of episodes (scene, start pose, episode seed), drawn as a lone
    :class:`~sea_torchrl.sim.env.IndoorExplorationEnv` seeded with that env's seed draws its own.

    A batched env draws all its envs' episodes from one generator, so its env ``i`` is not a lone env with
    any seed; resetting it to these draws (``reset(td, set_state=True)``) makes env ``i`` of a batch seeded
    ``[s, s + 1, ...]`` meet the episodes of a lone env seeded ``s + i``, as gymnasium's vector envs seed
    theirs. The draws are the simulator's (scene then start from the seed's generator, the episode seed from
    its ``seed + EPISODE_SEED_STREAM`` generator; ``scene_order="cycle"`` walks the pool from scene 0);
    ``tests/test_gym_goal.py`` checks them against plain resets of a lone env.

    Args:
        sim: the simulator whose scenes, start sampler and scene order the draws follow.
    """

    def __init__(self, sim: IndoorExplorationEnv) -> None:
        self.num_scenes = sim.scenes.num_scenes
        self.resolution = sim.scenes.resolution
        self.scene_order = sim.scene_order
        self.sampler = NavigableSampler(sim.scenes.navigable)
        self.seeds: list[int] = []
        self._rng: list[torch.Generator] = []
        self._episode_rng: list[torch.Generator] = []
        self._drawn: list[int] = []

    def seed(self, seeds: Sequence[int]) -> None:
        """Restart every env's stream: env ``i`` from ``seeds[i]``."""
        self.seeds = [int(s) for s in seeds]
        self._rng = [torch.Generator().manual_seed(s) for s in self.seeds]
        self._episode_rng = [torch.Generator().manual_seed(s + EPISODE_SEED_STREAM) for s in self.seeds]
        self._drawn = [0] * len(self.seeds)

    def draw(self) -> TensorDict:
        """The next episode of every env: ``scene_idx`` (K,) int64, ``start_pose`` (K, 3) float32,
        ``episode_seed`` (K,) int64, for ``reset(td, set_state=True)``."""
        scenes, poses, seeds = [], [], []
        for i, (rng, episode_rng) in enumerate(zip(self._rng, self._episode_rng, strict=True)):
            if self.scene_order == "cycle":
                scene = torch.tensor([self._drawn[i] % self.num_scenes])
            else:
                scene = torch.randint(self.num_scenes, (1,), generator=rng)
            table = scene.to(self.sampler.counts.device)  # the sampler's tables live on the env's device
            poses.append(self.sampler.sample_poses(table, rng, self.resolution).cpu())
            seeds.append(torch.randint(2**63 - 1, (1,), generator=episode_rng))
            scenes.append(scene)
            self._drawn[i] += 1
        return TensorDict(
            scene_idx=torch.cat(scenes),
            start_pose=torch.cat(poses),
            episode_seed=torch.cat(seeds),
            batch_size=[len(scenes)],
        )


class GoalPipeline:
    """The core both faces share: a :func:`~sea_torchrl.envs.make_env` pipeline of ``num_envs`` envs, their
    :class:`EpisodeStreams`, and the conversion of its tensordicts to numpy (batched, ``(K, ...)``).

    Args:
        config: the run's config (``config.env.num_envs`` is ignored: ``num_envs`` sets K).
        scenes: the user's own scenes instead of generated ones.
        num_envs: K.
    """

    def __init__(self, config: RunConfig, scenes: Sequence[Scene] | None, num_envs: int) -> None:
        self.config = config
        self.completion = config.completion.enabled
        self.env = make_env(config, num_envs, scenes)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = goal_spaces(self.env, self.completion)
        self.streams = EpisodeStreams(self.env.base_env)
        self.td: TensorDictBase | None = None  # the current observation's tensordict
        self.goal_cell: torch.Tensor | None = None  # (K, 2) int64 full-map cell of the last goal

    @property
    def info_keys(self) -> tuple[str, ...]:
        return TERMS + PROJECTED_METRICS + (COMPLETED_METRICS if self.completion else ())

    def reset(self, seeds: Sequence[int] | None) -> TensorDictBase:
        """Start new episodes: every env's stream restarts from ``seeds`` (None: it goes on)."""
        if seeds is not None:
            self.streams.seed(seeds)
            # The noise generator is the batch's (only the legacy uniform noise model reads it).
            self.env.set_seed(int(seeds[0]))
        device = self.env.device
        self.td = self.env.reset(self.streams.draw().to(device), set_state=True)
        self.goal_cell = None
        return self.td

    def step(self, goals: np.ndarray) -> TensorDictBase:
        """One goal period of every env: ``goals`` (K, 2) float32 in [-1, 1]^2; returns ``next``."""
        td = self.td
        goal = torch.as_tensor(goals, dtype=torch.float32, device=self.env.device)
        corner = td["agent_cell"] - td["agent_local_cell"]  # where the goal's local map lies on the full map
        self.goal_cell = goal_to_cell(goal, td["m_proj"].shape[-1]) + corner
        self.td = self.env.step(td.set("goal", goal))["next"]
        return self.td

    def observation(self, td: TensorDictBase) -> dict[str, np.ndarray]:
        """The observation keys of ``td`` as numpy, (K, ...) each."""
        return {key: td[key].cpu().numpy() for key in self.single_observation_space.spaces}

    def info(self, td: TensorDictBase) -> dict[str, np.ndarray]:
        """Reward terms and metrics of ``td``, (K,) float32 each."""
        return {key: td[key][:, 0].cpu().numpy() for key in self.info_keys}

    def check_goals(self, goals: Any) -> np.ndarray:
        """``goals`` as a (K, 2) float32 array; refused in one line unless finite and in [-1, 1]."""
        k = self.num_envs
        try:
            array = np.asarray(goals, dtype=np.float32).reshape(k, 2)
        except (TypeError, ValueError):
            array = None
        if array is None or not (np.isfinite(array).all() and (np.abs(array) <= 1.0).all()):
            shape = "(2,)" if k == 1 else f"({k}, 2)"
            raise ValueError(f"goal must be {shape} numbers in [-1, 1]; got {goals!r}")
        return array

    def picture(self, env: int = 0) -> np.ndarray:
        """The top-down picture of env ``env`` (:func:`~sea_torchrl.viz.map_image`): M_proj over the house's
        box, north up, the agent (red, with its heading) and the last goal (green cross)."""
        from sea_torchrl.viz import map_image, scene_box

        maps = full_maps(self.env)
        truth = maps.ground_truth[env].cpu().numpy()
        agent = self.td["agent_cell"][env].cpu().numpy()
        pose = np.array([agent[0], agent[1], float(self.td["pose"][env, 2])])
        goal = None if self.goal_cell is None else self.goal_cell[env].cpu().numpy()
        return map_image(maps.labels[env].cpu().numpy(), scene_box(truth), agent=pose, goal=goal)


class SemanticExplorationGym(gym.Env):
    """One agent choosing SEA's long-term goals; numpy observations.

    Env card (``M`` = ``mapping.local_size``, 128 by default):

    - observation: a ``Dict`` (:func:`goal_spaces`): ``m_proj`` (M, M) uint8, the local projected map's
      classes (0 = unknown); with ``completion.enabled``, ``m_cmplt`` (M, M) uint8, the completed local map,
      and ``m_conf`` (M, M) float32 in [0, 1], its confidence; ``agent_local_cell`` (2,) int64, the
      agent's ``(row, col)`` on the local map; ``pose`` (3,) float32, ``x, y`` metres and ``theta``
      radians in the world frame. These are the inputs of the SAC recipe's policy.
    - action: ``Box(-1, 1, (2,), float32)``, the long-term goal on the local map (``goal[0]`` along
      columns / world x, ``goal[1]`` along rows / world y), as :func:`~sea_torchrl.envs.make_env`'s ``goal``.
    - step: one goal period, ``planner.goal_period`` low-level steps (25) of the FMM controller toward the
      goal, mapping at every low-level step.
    - reward: SEA's (:class:`~sea_torchrl.transforms.SEAReward`, weights and ``conf_mode`` from
      ``config.reward``): ``r_cover + r_asc + r_conf``; without completion, ``r_asc`` is on ASCP and
      ``r_conf`` is 0.
    - info: the reward terms ``r_cover``, ``r_asc``, ``r_conf`` and the metrics ``covp``, ``ascp`` (and
      ``covc``, ``ascc`` with completion), floats, m^2 for the metrics; at reset the terms are 0.
    - termination: ``terminated`` is always False; ``truncated`` after ``env.max_steps`` low-level steps
      (500: 20 goal periods).
    - reset: ``reset(seed=s)`` gives the episodes of ``make_env`` seeded ``s`` (the first reset without a
      seed uses ``config.seed``); later resets draw the stream's next episode.

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (:meth:`GoalPipeline.picture`: M_proj, agent, goal).
        config: a :class:`~sea_torchrl.config.RunConfig`, or an :class:`~sea_torchrl.config.EnvConfig` for
            the env part of the defaults (``env.num_envs`` is ignored: one agent).
        scenes: the user's own scenes instead of generated ones.

    Examples:
        >>> import gymnasium, sea_torchrl
        >>> from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
        >>> small = RunConfig(env=EnvConfig(num_scenes=1), mapping=MappingConfig(map_size=256, local_size=64))
        >>> env = gymnasium.make(sea_torchrl.GOAL_ENV_ID, config=small)
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs), obs["m_proj"].shape
        (['agent_local_cell', 'm_proj', 'pose'], (64, 64))
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> abs(reward - (info["r_cover"] + info["r_asc"] + info["r_conf"])) < 1e-6, terminated
        (True, False)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        config: RunConfig | EnvConfig | None = None,
        scenes: Sequence[Scene] | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        config = as_run_config(config)
        _check_scenes(scenes)
        self.render_mode = render_mode
        self.pipeline = GoalPipeline(config, scenes, 1)
        self.observation_space = self.pipeline.single_observation_space
        self.action_space = self.pipeline.single_action_space
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = self.pipeline.config.seed
        self._seeded = True
        td = self.pipeline.reset(None if seed is None else [seed])
        return self._observation(td), self._info(td)

    def step(self, action: Any):
        td = self.pipeline.step(self.pipeline.check_goals(action))
        reward, truncated = float(td["reward"][0, 0]), bool(td["truncated"][0, 0])
        return self._observation(td), reward, False, truncated, self._info(td)

    def _observation(self, td: TensorDictBase) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in self.pipeline.observation(td).items()}

    def _info(self, td: TensorDictBase) -> dict[str, float]:
        return {k: float(v[0]) for k, v in self.pipeline.info(td).items()}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.pipeline.td is None:
            return None
        return self.pipeline.picture(0)


class SemanticExplorationVectorGym(VectorEnv):
    """``num_envs`` agents stepped as one batched :func:`~sea_torchrl.envs.make_env`, with next-step
    autoreset (gymnasium's default); the card is :class:`SemanticExplorationGym`'s, batched ``(K, ...)``.

    ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list of K ints seeds them one by one): env ``i``
    then meets the episodes, rewards and metrics of a lone env seeded ``s + i`` (:class:`EpisodeStreams`;
    with completion, equal to float rounding: the networks' sums run in batch-dependent order; with
    ``env.noise.model=uniform`` not equal, since that model draws per batch). ``info`` holds each key's
    (K,) float32 array and gymnasium's ``_key`` mask. All envs start together and last ``env.max_steps``
    low-level steps, so they truncate on the same step; the next step resets them all, ignores the goals
    and returns the new episodes' first observation with reward 0.

    Examples:
        >>> import gymnasium, sea_torchrl
        >>> from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
        >>> small = RunConfig(env=EnvConfig(num_scenes=1), mapping=MappingConfig(map_size=256, local_size=64))
        >>> envs = gymnasium.make_vec(sea_torchrl.GOAL_ENV_ID, num_envs=3, config=small)
        >>> obs, info = envs.reset(seed=0)
        >>> obs["m_proj"].shape, info["covp"].shape
        ((3, 64, 64), (3,))
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        config: RunConfig | EnvConfig | None = None,
        scenes: Sequence[Scene] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"the vector env renders nothing; render_mode must be None, got {render_mode!r}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1; got {num_envs!r}")
        config = as_run_config(config)
        _check_scenes(scenes)
        self.pipeline = GoalPipeline(config, scenes, num_envs)
        self.num_envs = num_envs
        self.single_observation_space = self.pipeline.single_observation_space
        self.single_action_space = self.pipeline.single_action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seeded = False
        self._needs_reset = False

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        seeds = self._seeds(seed)
        super().reset(seed=None if seeds is None else seeds[0])
        self._seeded = True
        self._needs_reset = False
        td = self.pipeline.reset(seeds)
        return self.pipeline.observation(td), self._info(td)

    def _seeds(self, seed: int | Sequence[int] | None) -> list[int] | None:
        k = self.num_envs
        if seed is None:
            seed = None if self._seeded else self.pipeline.config.seed
        if seed is None:
            return None
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(k)]
        if (
            isinstance(seed, Sequence)
            and len(seed) == k
            and all(isinstance(s, int | np.integer) and not isinstance(s, bool) for s in seed)
        ):
            return [int(s) for s in seed]
        raise ValueError(f"seed must be None, an int or a list of {k} ints; got {seed!r}")

    def step(self, actions: Any):
        k = self.num_envs
        goals = self.pipeline.check_goals(actions)
        if self._needs_reset:
            # Next-step autoreset: the envs ended together last step (class card), so all restart now; the
            # goals are ignored and the new episodes' first observation comes back with reward 0.
            self._needs_reset = False
            td = self.pipeline.reset(None)
            reward, truncated = np.zeros(k), np.zeros(k, bool)
        else:
            td = self.pipeline.step(goals)
            reward = td["reward"][:, 0].cpu().numpy().astype(np.float64)
            truncated = td["truncated"][:, 0].cpu().numpy()
            self._needs_reset = bool(truncated.any())
        return self.pipeline.observation(td), reward, np.zeros(k, bool), truncated, self._info(td)

    def _info(self, td: TensorDictBase) -> dict[str, np.ndarray]:
        info: dict[str, np.ndarray] = {}
        for key, value in self.pipeline.info(td).items():
            info[key] = value
            info[f"_{key}"] = np.ones(self.num_envs, bool)
        return info


__all__ = [
    "EpisodeStreams",
    "GoalPipeline",
    "SemanticExplorationGym",
    "SemanticExplorationVectorGym",
    "as_run_config",
    "goal_spaces",
]
