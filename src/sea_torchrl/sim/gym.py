"""Gymnasium faces of the simulator: a single env and a natively batched vector env (numpy in, numpy out).

Registered on ``import sea_torchrl`` as ``sea_torchrl/IndoorExploration-v0``::

    import gymnasium, sea_torchrl
    env = gymnasium.make("sea_torchrl/IndoorExploration-v0")
    envs = gymnasium.make_vec("sea_torchrl/IndoorExploration-v0", num_envs=8)  # one batched simulator

Both build on :class:`~sea_torchrl.sim.env.IndoorExplorationEnv`, so a vector env of ``N`` is one batched
step, not ``N`` copies.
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
from tensordict import TensorDict

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.config import EnvConfig, RunConfig
from sea_torchrl.sim.scene import Scene, SceneTensors


def pose_space(scenes: SceneTensors) -> spaces.Box:
    """The space of ``pose`` (3,) float32 ``x, y`` metres and ``theta`` radians in houses of ``scenes``
    (shared with the goal-level face, :mod:`sea_torchrl.gym_goal`)."""
    hh, ww = scenes.grid_shape
    extent = float(max(hh, ww) * scenes.resolution)
    low = np.array([0.0, 0.0, -np.pi], np.float32)
    return spaces.Box(low, np.array([extent, extent, np.pi], np.float32), dtype=np.float32)


def _single_spaces(env) -> tuple[spaces.Dict, spaces.Discrete]:
    cam = env.camera
    h, w = cam.image_height, cam.image_width
    obs = spaces.Dict(
        {
            "depth": spaces.Box(0.0, cam.max_depth, (1, h, w), np.float32),
            "semantic": spaces.Box(0, NUM_CLASSES - 1, (h, w), np.uint8),
            "pose": pose_space(env.scenes),
            "collision": spaces.MultiBinary(1),
        }
    )
    return obs, spaces.Discrete(3)


def _to_numpy(td: TensorDict) -> dict[str, np.ndarray]:
    return {
        "depth": td["depth"].cpu().numpy(),
        "semantic": td["semantic"].cpu().numpy(),
        "pose": td["pose"].cpu().numpy(),
        "collision": td["collision"].cpu().numpy().astype(np.int8),
    }


def _build(config: EnvConfig | None, scenes: Sequence[Scene] | None, num_envs: int, seed: int, device: str):
    from sea_torchrl.envs import make_sim_env  # late: envs imports the TorchRL env

    return make_sim_env(RunConfig(seed=seed, device=device, env=config or EnvConfig()), num_envs, scenes)


class IndoorExplorationGym(gym.Env):
    """One agent, numpy observations; see :class:`~sea_torchrl.sim.env.IndoorExplorationEnv` for the card.

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (the semantic view beside the depth view).
        config: simulator settings (``EnvConfig().num_envs`` is ignored: one agent).
        scenes: the user's own scenes instead of generated ones.
        device: torch device of the simulator.

    Examples:
        >>> import gymnasium, sea_torchrl
        >>> env = gymnasium.make(sea_torchrl.ENV_ID, config=EnvConfig(num_scenes=1))
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs), obs["semantic"].shape
        (['collision', 'depth', 'pose', 'semantic'], (128, 128))
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        scenes: Sequence[Scene] | None = None,
        device: str = "cpu",
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self.render_mode = render_mode
        self._env = _build(config, scenes, 1, 0, device)
        self.observation_space, self.action_space = _single_spaces(self._env)
        self._last: dict[str, np.ndarray] | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        obs = {k: v[0] for k, v in _to_numpy(self._env.reset()).items()}
        self._last = obs
        return obs, {}

    def step(self, action: Any):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an int in [0, 3); got {action!r}")
        td = TensorDict({"action": torch.tensor([int(action)], device=self._env.device)}, batch_size=[1])
        nxt = self._env.step(td)["next"]
        obs = {k: v[0] for k, v in _to_numpy(nxt).items()}
        self._last = obs
        return obs, float(nxt["reward"][0, 0]), False, bool(nxt["truncated"][0, 0]), {}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self._last is None:
            return None
        from sea_torchrl.viz import frame_image

        return frame_image(self._last["depth"][0], self._last["semantic"], self._env.camera.max_depth)


class IndoorExplorationVectorGym(VectorEnv):
    """``num_envs`` agents stepped as one batch, with next-step autoreset (Gymnasium's default).

    Examples:
        >>> import gymnasium, sea_torchrl
        >>> envs = gymnasium.make_vec(sea_torchrl.ENV_ID, num_envs=3, config=EnvConfig(num_scenes=1))
        >>> obs, info = envs.reset(seed=0)
        >>> obs["depth"].shape
        (3, 1, 128, 128)
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        config: EnvConfig | None = None,
        scenes: Sequence[Scene] | None = None,
        device: str = "cpu",
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"the vector env renders nothing; render_mode must be None, got {render_mode!r}")
        self._env = _build(config, scenes, num_envs, 0, device)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _single_spaces(self._env)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._needs_reset = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        self._needs_reset[:] = False
        return _to_numpy(self._env.reset()), {}

    def step(self, actions: Any):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not self.action_space.contains(actions.astype(np.int64)):
            raise ValueError(f"actions must be {self.num_envs} ints in [0, 3); got {actions!r}")
        env = self._env
        n = self.num_envs
        td = TensorDict(
            {"action": torch.as_tensor(actions, dtype=torch.long, device=env.device)}, batch_size=[n]
        )
        resetting = torch.as_tensor(self._needs_reset, device=env.device)
        if resetting.any():
            # Next-step autoreset: envs that ended last step are reset now and ignore their action; the
            # others step. A reset env's observation is the reset one, since it does not step.
            out = env.reset(TensorDict({"_reset": resetting[:, None]}, batch_size=[n]))
            td.set("_step", ~resetting)
        nxt = env.step(td)["next"] if not resetting.all() else out.set("reward", torch.zeros(n, 1))
        truncated = nxt["truncated"][:, 0].cpu().numpy() & ~self._needs_reset
        self._needs_reset = truncated.copy()
        reward = nxt["reward"][:, 0].cpu().numpy().astype(np.float64)
        return _to_numpy(nxt), reward, np.zeros(self.num_envs, bool), truncated, {}


__all__ = ["IndoorExplorationGym", "IndoorExplorationVectorGym"]
