"""`IndoorExplorationEnv`: a natively batched TorchRL env over procedural (or user-given) 2.5-D houses.

Build it from a list of scenes (:func:`~sea_torchrl.sim.scenes.load_split`,
:func:`~sea_torchrl.sim.scene_io.load_scene`, ...) or, from a run config, with
:func:`sea_torchrl.envs.make_sim_env`; the class docstring is its env card.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from sea_torchrl.backend import check_backend
from sea_torchrl.camera import Camera
from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.masks import masked_envs, reset_envs
from sea_torchrl.sim.motion import NUM_ACTIONS, NavigableSampler, is_navigable, step_agents
from sea_torchrl.sim.render import RayCaster
from sea_torchrl.sim.scene import DEFAULT_AGENT_RADIUS, DEFAULT_STEP_HEIGHT, Scene, SceneTensors
from sea_torchrl.sim.scenes import SCENE_ORDERS
from sea_torchrl.sim.segmentation import SegmentationNoise, corrupt_observation

#: Offset of the episode-seed generator's seed from the env's seed (the noise generator takes seed + 1).
EPISODE_SEED_STREAM = 2


class IndoorExplorationEnv(EnvBase):
    """Batched egocentric exploration of 2.5-D houses.

    Env card (``N = num_envs``, ``h, w`` = the camera's image size):

    - observation: ``depth`` (N, 1, h, w) float32 metres, forward distance, 0 = no return within
      ``camera.max_depth``; ``semantic`` (N, h, w) uint8 class of the surface each pixel sees (0 = nothing),
      corrupted by ``noise`` (a stand-in for a learned segmenter); ``pose`` (N, 3) float32 ``x, y`` metres
      and ``theta`` radians in the world frame (exact, as the paper's ground-truth pose sensor);
      ``collision`` (N, 1) bool, the last forward move was blocked; ``scene_idx`` (N,) int64, the scene of
      :attr:`scenes` each env's episode is in (metrics build the ground truth from it); ``start_pose``
      (N, 3) float32, the episode's start pose; ``episode_seed`` (N,) int64, the episode's seed.
    - action: ``action`` (N,) int64, ``Categorical(3)``: 0 MoveForward ``forward_step`` metres,
      1 TurnLeft ``turn_angle_deg``, 2 TurnRight.
    - reward: ``reward`` (N, 1) float32, always 0 here: the learning signal comes from the mapping and
      reward transforms stacked on this env.
    - termination: never ``terminated``; ``truncated`` (and ``done``) after ``max_steps`` steps.
    - reset: each reset env draws a scene of its pool (``scene_order``) and a uniformly random navigable
      start with a uniform heading, or ``start_pose``, and an ``episode_seed`` (:attr:`episode_seed`, which
      keys the noise) from the env's seed; ``"_reset"`` resets only the masked envs (an all-False mask
      changes nothing) and ``"_step"`` steps only the masked envs (likewise).
    - state: ``scene_idx``, ``start_pose`` and ``episode_seed`` are also the env's state (``state_spec``):
      ``env.reset(td, set_state=True)`` starts the reset envs at the episodes ``td`` names, each entry
      (N,)-batched, read for the reset envs only, and drawn as above where ``td`` lacks it (an episode file's
      :func:`~sea_torchrl.episodes.reset_tensordict`); a plain reset, and TorchRL's automatic resets,
      ignore them (TorchRL's ``set_state`` convention), so that a rollout's last state never replays.

    The ground truth stays out of the observations: :attr:`scenes` (the padded scene batch) and
    :attr:`scene_idx` (each env's scene) serve metrics.

    Args:
        scenes: the scene pool, all of one resolution; or a prebuilt :class:`SceneTensors` on ``device``
            (shared, not copied: many envs can hold one pool), whose ``navigable`` must suit the agent.
        num_envs: ``N``.
        camera: the egocentric camera.
        noise: observation noise; ``SegmentationNoise.exact()`` for ground-truth observations.
        forward_step: metres per MoveForward.
        turn_angle_deg: degrees per turn.
        max_steps: episode length in steps.
        agent_radius: metres, for collisions.
        step_height: metres; taller cells block the agent.
        scene_order: ``"random"`` (a seeded draw per reset) or ``"cycle"`` (env ``i`` starts in scene
            ``i mod P`` and every reset moves it ``N`` scenes on, so a run visits the pool in a fixed order).
        start_pose: (N, 3) or (3,) float32 fixed start pose(s) instead of random ones; must be navigable.
        backend: how motion, rendering and label noise run, one of :data:`~sea_torchrl.backend.BACKENDS`
            (``auto``: the compiled kernels on a CPU, torch ops elsewhere; the observations are the same).
        mt_kernel: draw the label noise's bleed bytes with the compiled copy of torch's CPU Mersenne
            Twister, which reads torch's private generator state (the same observations, a faster step;
            see :func:`~sea_torchrl.sim.segmentation.random_words`).
        seed: the env's seed (scenes, starts and noise draw from it).
        device: where the state and the observations live.

    Examples:
        >>> import numpy as np
        >>> from sea_torchrl.categories import FLOOR, WALL
        >>> grid = np.full((40, 40), FLOOR, np.uint8); grid[[0, -1], :] = WALL; grid[:, [0, -1]] = WALL
        >>> room = Scene.from_grids(grid, np.where(grid == WALL, 2.5, 0).astype(np.float32), resolution=0.05)
        >>> env = IndoorExplorationEnv(scenes=[room], num_envs=2, noise=SegmentationNoise.exact(), seed=0)
        >>> td = env.rollout(3)
        >>> td["next", "depth"].shape, td["next", "semantic"].dtype
        (torch.Size([2, 3, 1, 128, 128]), torch.uint8)
    """

    # Reset entries name episodes (card, "state"): TorchRL then passes ``set_state`` to ``_reset``.
    _supports_set_state = True

    def __init__(
        self,
        scenes: Sequence[Scene] | SceneTensors,
        *,
        num_envs: int = 1,
        camera: Camera | None = None,
        noise: SegmentationNoise | None = None,
        forward_step: float = 0.25,
        turn_angle_deg: float = 30.0,
        max_steps: int = 500,
        agent_radius: float = DEFAULT_AGENT_RADIUS,
        step_height: float = DEFAULT_STEP_HEIGHT,
        scene_order: str = "random",
        start_pose: torch.Tensor | Sequence[float] | None = None,
        backend: str = "auto",
        mt_kernel: bool = False,
        seed: int = 0,
        device: torch.device | str = "cpu",
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1; got {num_envs!r}")
        if not isinstance(scenes, SceneTensors) and not scenes:
            raise ValueError("scenes must hold at least one Scene")
        if scene_order not in SCENE_ORDERS:
            raise ValueError(f"scene_order must be one of {SCENE_ORDERS}; got {scene_order!r}")
        if forward_step <= 0 or not 0 < turn_angle_deg < 180 or max_steps < 1:
            raise ValueError(
                f"need forward_step > 0 m, turn_angle_deg in (0, 180), max_steps >= 1; got {forward_step}, "
                f"{turn_angle_deg}, {max_steps}"
            )
        check_backend(backend)
        if not isinstance(mt_kernel, bool):
            raise TypeError(f"mt_kernel must be a bool; got {mt_kernel!r}")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.backend = backend
        self.mt_kernel = mt_kernel
        self.camera = camera if camera is not None else Camera()
        self.noise = noise if noise is not None else SegmentationNoise()
        self.forward_step = float(forward_step)
        self.turn_angle = math.radians(turn_angle_deg)
        self.max_steps = int(max_steps)
        self.scene_order = scene_order
        if isinstance(scenes, SceneTensors):
            self.scenes = scenes
        else:
            self.scenes = SceneTensors.stack(
                [s.with_agent(agent_radius, step_height) for s in scenes], self.device
            )
        self._sampler = NavigableSampler(self.scenes.navigable)
        self._caster = RayCaster(self.camera, self.scenes.resolution, device=self.device, backend=backend)
        self._start_pose = self._check_start_pose(start_pose)

        n = num_envs
        # Per-env state, mutated in place.
        self.pose = torch.zeros(n, 3, device=self.device)
        self.scene_idx = torch.zeros(n, dtype=torch.long, device=self.device)
        self.step_count = torch.zeros(n, dtype=torch.long, device=self.device)
        # Keys the observation noise's random streams (with step_count): set at each env's reset.
        self.episode_seed = torch.zeros(n, dtype=torch.long, device=self.device)
        self.episode_start = torch.zeros(n, 3, device=self.device)  # each episode's start pose
        self._resets = torch.zeros(n, dtype=torch.long, device=self.device)
        self._last_depth: torch.Tensor | None = None
        self._last_semantic: torch.Tensor | None = None
        self._make_specs()
        self.set_seed(seed)

    # ----------------------------------------------------------------------------------------------- specs
    def _make_specs(self) -> None:
        n, h, w = self.batch_size[0], self.camera.image_height, self.camera.image_width
        self.observation_spec = Composite(
            depth=Bounded(
                0.0, self.camera.max_depth, shape=(n, 1, h, w), dtype=torch.float32, device=self.device
            ),
            semantic=Bounded(0, NUM_CLASSES - 1, shape=(n, h, w), dtype=torch.uint8, device=self.device),
            pose=Unbounded(shape=(n, 3), dtype=torch.float32, device=self.device),
            collision=Binary(n=1, shape=(n, 1), dtype=torch.bool, device=self.device),
            scene_idx=Categorical(self.scenes.num_scenes, shape=(n,), dtype=torch.int64, device=self.device),
            start_pose=Unbounded(shape=(n, 3), dtype=torch.float32, device=self.device),
            episode_seed=Unbounded(shape=(n,), dtype=torch.int64, device=self.device),
            shape=(n,),
            device=self.device,
        )
        # The episode is also state (the card's "state"): TransformedEnv passes state entries down to _reset.
        obs = self.observation_spec
        self.state_spec = Composite(
            {k: obs[k].clone() for k in ("scene_idx", "start_pose", "episode_seed")},
            shape=(n,),
            device=self.device,
        )
        self.action_spec = Categorical(NUM_ACTIONS, shape=(n,), dtype=torch.int64, device=self.device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        flag = Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(n,), device=self.device
        )

    def _check_start_pose(self, start_pose: torch.Tensor | Sequence[float] | None) -> torch.Tensor | None:
        if start_pose is None:
            return None
        pose = torch.as_tensor(start_pose, dtype=torch.float32, device=self.device)
        n = self.batch_size[0]
        if pose.shape == (3,):
            pose = pose.expand(n, 3)
        if pose.shape != (n, 3):
            raise ValueError(f"start_pose must have shape (3,) or ({n}, 3); got {tuple(pose.shape)}")
        scene = self._first_scenes()
        ok = is_navigable(self.scenes.navigable, scene, pose[:, None, :2], self.scenes.resolution)[:, 0]
        if not ok.all():
            bad = torch.nonzero(~ok).flatten().tolist()
            raise ValueError(f"start_pose of envs {bad} is not navigable in its scene: {pose[bad].tolist()}")
        return pose.clone()

    def _first_scenes(self) -> torch.Tensor:
        """Scenes of the first episode of each env when the order is known in advance (cycle), else 0."""
        n, p = self.batch_size[0], self.scenes.num_scenes
        if self.scene_order == "cycle":
            return torch.arange(n, device=self.device) % p
        return torch.zeros(n, dtype=torch.long, device=self.device)

    # ------------------------------------------------------------------------------------------------ seed
    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        # Resets draw on the CPU so that scenes and starts do not depend on the device; noise draws where the
        # images are.
        self._rng = torch.Generator().manual_seed(seed)
        self._noise_rng = torch.Generator(device=self.device).manual_seed(seed + 1)
        # Episode seeds from a generator of their own, so that the scene and start draws stay as they were.
        self._episode_rng = torch.Generator().manual_seed(seed + EPISODE_SEED_STREAM)

    # ------------------------------------------------------------------------------------------------ core
    def _observe(self, envs: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Render and corrupt the views of ``envs`` (an index tensor; all when None)."""
        idx = slice(None) if envs is None else envs
        depth, semantic = self._caster(self.scenes, self.scene_idx[idx], self.pose[idx])
        # The viewpoint noise keys each frame by (episode_seed, step): the same whatever the batch.
        return corrupt_observation(depth, semantic, self.noise, self._noise_rng,
                                   max_depth=self.camera.max_depth, backend=self.backend,
                                   mt_kernel=self.mt_kernel, camera=self.camera,
                                   episode_seed=self.episode_seed[idx], step=self.step_count[idx],
                                   pose=self.pose[idx])

    def _reset_entry(self, tensordict: TensorDictBase | None, key: str, shape: tuple[int, ...],
                     dtype: torch.dtype, envs: torch.Tensor) -> torch.Tensor | None:
        """The ``key`` entry of a reset tensordict (``shape``, ``dtype``) for the envs ``envs``; None where
        there is none."""
        given = None if tensordict is None else tensordict.get(key, None)
        if given is None:
            return None
        if not isinstance(given, torch.Tensor) or given.dtype != dtype or given.numel() != math.prod(shape):
            raise ValueError(f"the reset entry {key!r} must be a {shape} {str(dtype).removeprefix('torch.')} "
                             f"tensor; got {getattr(given, 'dtype', type(given))} "
                             f"{tuple(getattr(given, 'shape', ()))}")
        return given.reshape(shape).to(self.device)[envs]

    def _draw_episodes(self, envs: torch.Tensor, tensordict: TensorDictBase | None) -> None:
        """New scene and start pose for the envs indexed by ``envs``: the ``"scene_idx"`` and ``"start_pose"``
        entries of ``tensordict`` (a reset with ``set_state``; None: none) where it has them, else drawn."""
        n, p = self.batch_size[0], self.scenes.num_scenes
        scene = self._reset_entry(tensordict, "scene_idx", (n,), torch.int64, envs)
        if scene is None:
            if self.scene_order == "cycle":
                scene = (envs + self._resets[envs] * n) % p
            else:
                scene = torch.randint(p, (len(envs),), generator=self._rng).to(self.device)
        elif not ((scene >= 0) & (scene < p)).all():
            raise ValueError(f"the reset entry 'scene_idx' must lie in [0, {p}) (the scene pool); got "
                             f"{scene.tolist()} for envs {envs.tolist()}")
        pose = self._reset_entry(tensordict, "start_pose", (n, 3), torch.float32, envs)
        if pose is not None:
            ok = is_navigable(self.scenes.navigable, scene, pose[:, None, :2], self.scenes.resolution)[:, 0]
            ok &= torch.isfinite(pose).all(-1)
            if not ok.all():
                raise ValueError(f"the reset entry 'start_pose' of envs {envs[~ok].tolist()} is not "
                                 f"navigable in scenes {scene[~ok].tolist()}: {pose[~ok].tolist()}")
        elif self._start_pose is not None:
            pose = self._start_pose[envs]
        else:
            pose = self._sampler.sample_poses(scene, self._rng, self.scenes.resolution).to(self.device)
        self._resets[envs] += 1
        self.scene_idx[envs] = scene
        self.pose[envs] = pose
        self.episode_start[envs] = pose
        self.step_count[envs] = 0

    def _set_episode_seeds(self, tensordict: TensorDictBase | None, envs: torch.Tensor) -> None:
        """``episode_seed`` of the envs indexed by ``envs``: the reset tensordict's ``"episode_seed"`` entry
        ((N,) int64, read for those envs only) where it has one, else a draw from the env's seed."""
        seeds = self._reset_entry(tensordict, "episode_seed", (self.batch_size[0],), torch.int64, envs)
        if seeds is None:
            seeds = torch.randint(2**63 - 1, (len(envs),), generator=self._episode_rng)
        self.episode_seed[envs] = seeds.to(self.device)

    def _reset(self, tensordict: TensorDictBase | None, set_state: bool = False,
               **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        # The first reset draws every env, whatever the mask: none has an observation yet.
        envs = reset_envs(tensordict if self._last_depth is not None else None, n, self.device)
        if len(envs):  # an all-False mask (collectors send one) draws and renders nothing
            episodes = tensordict if set_state else None  # the card's "state": entries only with set_state
            self._draw_episodes(envs, episodes)
            self._set_episode_seeds(episodes, envs)
            depth, semantic = self._observe(envs)
            if self._last_depth is None or len(envs) == n:
                self._last_depth, self._last_semantic = depth, semantic
            else:
                # Fresh tensors, never mutated later: envs not reset keep their last observation.
                self._last_depth = self._last_depth.index_copy(0, envs, depth)
                self._last_semantic = self._last_semantic.index_copy(0, envs, semantic)
        return self._output(collision=torch.zeros(n, dtype=torch.bool, device=self.device), with_reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.batch_size[0]
        envs = masked_envs(tensordict, "_step", n, self.device)
        new_pose, collision = step_agents(
            self.pose,
            tensordict.get("action"),
            self.scenes.navigable,
            self.scene_idx,
            self.scenes.resolution,
            forward_step=self.forward_step,
            turn_angle=self.turn_angle,
            backend=self.backend,
        )
        if envs is None:
            self.pose.copy_(new_pose)
            self.step_count += 1
            self._last_depth, self._last_semantic = self._observe()
        else:
            self.pose[envs] = new_pose[envs]
            self.step_count[envs] += 1
            collision = collision & tensordict.get("_step").reshape(n)
            if len(envs):  # an all-False mask renders nothing
                depth, semantic = self._observe(envs)
                self._last_depth = self._last_depth.index_copy(0, envs, depth)
                self._last_semantic = self._last_semantic.index_copy(0, envs, semantic)
        return self._output(collision=collision, with_reward=True)

    def _output(self, collision: torch.Tensor, with_reward: bool) -> TensorDictBase:
        n = self.batch_size[0]
        truncated = (self.step_count >= self.max_steps)[:, None]
        out = TensorDict(
            {
                "depth": self._last_depth,
                "semantic": self._last_semantic,
                "pose": self.pose.clone(),
                "collision": collision[:, None],
                "scene_idx": self.scene_idx.clone(),
                "start_pose": self.episode_start.clone(),
                "episode_seed": self.episode_seed.clone(),
                "done": truncated.clone(),
                "terminated": torch.zeros_like(truncated),
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )
        if with_reward:
            out.set("reward", torch.zeros(n, 1, device=self.device))
        return out

    # ---------------------------------------------------------------------------------------- ground truth
    def ground_truth_semantic(self) -> torch.Tensor:
        """(N, H, W) uint8: each env's top-down ground-truth map in its scene's grid (padded with void)."""
        return self.scenes.semantic[self.scene_idx]
