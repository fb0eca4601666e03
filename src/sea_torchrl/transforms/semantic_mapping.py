"""`SemanticMapping`: the full projected map M_proj of every env, and the local crops the policy sees."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Composite

from sea_torchrl.backend import check_backend
from sea_torchrl.camera import Camera
from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.geometry import world_to_cell
from sea_torchrl.mapping import (
    DEFAULT_FUSION,
    NEAR_RANGE,
    FrameProjection,
    FusedCells,
    HeightBands,
    ViewEvidence,
    blind_floor_distance,
    check_fusion,
    check_near_range,
    crop_at,
    fuse_window,
    mark_near_floor,
    project_frame,
)
from sea_torchrl.transforms.base import EnvTransform, selected


@dataclass
class MapState:
    """Per-env map buffers, allocated once at full size and mutated in place.

    Attributes:
        labels: (N, F, F) uint8, M_proj: the class of each cell, 0 = unknown.
        obstacle: (N, F, F) bool, seen as an obstacle (planning).
        explored: (N, F, F) bool, seen at all (planning).
        visited: (N, F, F) bool, cells the agent stood on.
        origin: (N, 2) float32, world ``x, y`` metres of map cell (0, 0)'s corner; a whole number of cells, so
            scene grids (corner at world 0, 0) and the map align cell for cell.
        evidence: the per-cell evidence of the fusion mode, (N, F, F, C) uint8
            (:class:`~sea_torchrl.mapping.evidence.ViewEvidence`); None for ``fusion="last"``.
    """

    labels: torch.Tensor
    obstacle: torch.Tensor
    explored: torch.Tensor
    visited: torch.Tensor
    origin: torch.Tensor
    evidence: ViewEvidence | None = None
    #: The last step's fusion of all envs (frame and written cells), for incremental metrics.
    last_update: tuple[FrameProjection, FusedCells] | None = None

    @classmethod
    def empty(cls, n: int, size: int, device: torch.device, fusion: str = "last") -> MapState:
        grid = (n, size, size)
        return cls(
            labels=torch.zeros(grid, dtype=torch.uint8, device=device),
            obstacle=torch.zeros(grid, dtype=torch.bool, device=device),
            explored=torch.zeros(grid, dtype=torch.bool, device=device),
            visited=torch.zeros(grid, dtype=torch.bool, device=device),
            origin=torch.zeros(n, 2, device=device),
            evidence=ViewEvidence.empty(fusion, grid, device),
        )

    def grids(self) -> tuple[torch.Tensor, ...]:
        """The labels, obstacle, explored maps and the evidence maps, the ones a fusion writes."""
        return (self.labels, self.obstacle, self.explored, *((self.evidence.data,) if self.evidence else ()))

    def clear(self, envs: torch.Tensor | None) -> None:
        """Empty the maps of ``envs`` (all when None)."""
        for grid in (*self.grids(), self.visited):
            if envs is None:
                grid.zero_()
            else:
                grid.index_fill_(0, envs, 0)


class SemanticMapping(EnvTransform):
    """Projects every frame into a full semantic map per env and emits agent-centred local crops.

    Card:

    - in keys: ``depth`` (N, 1, h, w) float32 metres, ``semantic`` (N, h, w) uint8, ``pose`` (N, 3) float32.
    - out keys: ``m_proj`` (N, M, M) uint8 local crop of M_proj (allocentric, 0 = unknown); ``m_obstacle`` and
      ``m_explored`` (N, M, M) bool local crops of the planning masks (with ``near_floor``, explored also
      holds the visibly free floor in front of the camera that no image row reaches);
      ``agent_cell`` (N, 2) int64, the agent's ``row, col`` on the full map; ``agent_local_cell`` (N, 2)
      int64, on the local crop.
    - runs: at every low-level step and at reset (written by :meth:`_reset`: TorchRL does not call ``_call``
      at reset). Place it on the low-level env, before any goal-period transform.
    - state: :class:`MapState` buffers of ``N x F x F`` (``F = map_size``), allocated at the first reset and
      mutated in place, one per base env (:class:`~sea_torchrl.transforms.base.EnvTransform`); a reset
      clears only the envs of ``"_reset"``. The full maps and origins are published on the env's
      :class:`~sea_torchrl.transforms.full_maps.FullMaps` (``labels``, ``obstacle``, ``explored``,
      ``visited``, ``origin``, ``resolution``); with a fusion mode other than ``last`` the state also holds
      its per-cell evidence (:class:`~sea_torchrl.mapping.evidence.ViewEvidence`, 2 or 4 bytes per cell).

    The full map is centred on each episode's start (SemExp's convention): ``map_size`` cells of
    ``resolution`` metres (paper: 1280 x 0.0375 m = 48 m). The local crop is ``local_size`` cells
    (paper: 128) around the agent, shifted inward at the full map's border as in SemExp, so
    ``agent_local_cell`` is the crop centre except near the border. How a new observation of a cell changes
    its label is ``fusion`` (:func:`~sea_torchrl.mapping.fusion.fuse_window`): the newest view, the best
    view, or quality-weighted votes, views ranked by the quality of the observed depth
    (:mod:`~sea_torchrl.mapping.view_quality`).

    Args:
        camera: the camera that made the frames (intrinsics, mount height, range).
        resolution: metres per map cell.
        map_size: F, cells per side of the full map.
        local_size: M, cells per side of the local crop, <= F.
        bands: the height bands sorting points into floor, obstacle and dropped.
        near_floor: also mark as explored the visibly free floor in front of the camera that no image row
            reaches (:func:`~sea_torchrl.mapping.near_floor.near_floor_cells`); frontier explorers need it,
            plain mapping does not (it costs about 15 % of a step at N = 64).
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`, how the projection, fusion, near floor and
            crops run: torch ops (any device), or on a CPU the compiled kernels of
            :mod:`sea_torchrl.mapping` (the same maps, crops and ``last_update``, bit for
            bit, several times faster); ``auto`` picks the kernels on a CPU. The projected
            :class:`~sea_torchrl.transforms.exploration_metrics.ExplorationMetrics` of the env follows it.
        fusion: one of :data:`~sea_torchrl.mapping.evidence.FUSION_MODES`: ``last`` (the newest non-void
            label wins), ``best_view`` (the label of the best view so far) or ``votes`` (the leader of
            quality-weighted votes for two classes).
        near_range: metres, > 0: the view quality's range scale
            (:func:`~sea_torchrl.mapping.view_quality.view_quality`); unused by ``last``.

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from sea_torchrl.sim.env import IndoorExplorationEnv
        >>> from sea_torchrl.sim.scenes import load_split
        >>> scenes = load_split("train", 1)
        >>> env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=2),
        ...                      SemanticMapping(Camera(), scenes[0].resolution))
        >>> td = env.rollout(3)
        >>> td["next", "m_proj"].shape, td["next", "m_proj"].dtype
        (torch.Size([2, 3, 128, 128]), torch.uint8)
    """

    def __init__(
        self,
        camera: Camera,
        resolution: float,
        map_size: int = 1280,
        local_size: int = 128,
        bands: HeightBands | None = None,
        near_floor: bool = False,
        backend: str = "auto",
        fusion: str = DEFAULT_FUSION,
        near_range: float = NEAR_RANGE,
    ) -> None:
        if (
            not isinstance(map_size, int)
            or not isinstance(local_size, int)
            or not 1 <= local_size <= map_size
        ):
            raise ValueError(
                f"need ints 1 <= local_size <= map_size; got local_size={local_size!r}, map_size={map_size!r}"
            )
        if not resolution > 0:
            raise ValueError(f"resolution must be > 0 metres per cell; got {resolution!r}")
        super().__init__(
            in_keys=["depth", "semantic", "pose"],
            out_keys=["m_proj", "m_obstacle", "m_explored", "agent_cell", "agent_local_cell"],
        )
        self.camera = camera
        self.resolution = float(resolution)
        self.map_size = map_size
        self.local_size = local_size
        self.bands = bands if bands is not None else HeightBands(obstacle_high=camera.mount_height)
        self.near_floor = bool(near_floor)
        self.backend = check_backend(backend)
        self.fusion = check_fusion(fusion)
        check_near_range(near_range)
        self.near_range = float(near_range)

    # -------------------------------------------------------------------------------------------- helpers
    def agent_cells(self, pose: torch.Tensor, envs: torch.Tensor | slice = slice(None)) -> torch.Tensor:
        """(N, 2) int64 full-map ``row, col`` of each agent (of ``envs``)."""
        return world_to_cell(pose[:, :2] - self.state.origin[envs], self.resolution)

    def _integrate(self, obs: TensorDictBase, envs: torch.Tensor | slice) -> None:
        """Project the frames of ``envs`` and fuse them into their maps."""
        s = self.state
        pose = obs.get("pose")
        frame = project_frame(
            obs.get("depth"),
            obs.get("semantic"),
            pose,
            self.camera,
            self.resolution,
            s.origin[envs],
            self.bands,
            self.backend,
            near_range=None if self.fusion == "last" else self.near_range,
        )
        if isinstance(envs, slice):
            s.last_update = (frame, fuse_window(s.labels, s.obstacle, s.explored, frame, self.backend,
                                                s.evidence))
        else:
            # Fusion works on contiguous maps: gather the reset envs' maps, fuse, scatter back.
            grids = [grid[envs] for grid in s.grids()]
            evidence = ViewEvidence(grids[3]) if s.evidence else None
            fuse_window(*grids[:3], frame, self.backend, evidence)
            for full, part in zip(s.grids(), grids, strict=True):
                full[envs] = part
        if self.near_floor:
            self._mark_near_floor(obs, envs)
        cell = self.agent_cells(pose, envs).clamp(0, self.map_size - 1)
        visited = s.visited[envs] if not isinstance(envs, slice) else s.visited
        visited[torch.arange(len(cell), device=cell.device), cell[:, 0], cell[:, 1]] = True
        if not isinstance(envs, slice):
            s.visited[envs] = visited

    def _mark_near_floor(self, obs: TensorDictBase, envs: torch.Tensor | slice) -> None:
        """Explored (not labelled): the free floor in front of the camera that no image row reaches
        (:func:`~sea_torchrl.mapping.near_floor.near_floor_cells`), so explorers do not circle it."""
        s = self.state
        mark_near_floor(
            s.explored, obs.get("depth"), obs.get("pose"), self.camera, self.resolution, s.origin[envs],
            blind_floor_distance(self.camera), None if isinstance(envs, slice) else envs, self.backend,
        )

    def _write_outputs(self, out: TensorDictBase) -> None:
        s = self.state
        cell = self.agent_cells(out.get("pose"))
        half = self.local_size // 2
        corner = (cell - half).clamp(0, self.map_size - self.local_size)
        size = (self.local_size, self.local_size)
        out.set("m_proj", crop_at(s.labels, corner, size, backend=self.backend))
        out.set("m_obstacle", crop_at(s.obstacle, corner, size, backend=self.backend))
        out.set("m_explored", crop_at(s.explored, corner, size, backend=self.backend))
        out.set("agent_cell", cell)
        out.set("agent_local_cell", cell - corner)

    # ---------------------------------------------------------------------------------------------- hooks
    def _allocate(self, tensordict_reset: TensorDictBase) -> MapState:
        device = tensordict_reset.device or tensordict_reset.get("pose").device
        state = MapState.empty(tensordict_reset.batch_size[0], self.map_size, device, self.fusion)
        self._publish(resolution=self.resolution, origin=state.origin, labels=state.labels,
                      obstacle=state.obstacle, explored=state.explored, visited=state.visited)
        return state

    def _clear(self, state: MapState, envs: torch.Tensor | None) -> None:
        state.clear(envs)

    def _write_reset(
        self, state: MapState, tensordict_reset: TensorDictBase, envs: torch.Tensor | None
    ) -> None:
        if envs is None or len(envs):
            pose = tensordict_reset.get("pose")[selected(envs)]
            # Centre the map on the start, snapped to whole cells so that map and scene grids align.
            start = torch.floor(pose[:, :2] / self.resolution) - self.map_size // 2
            state.origin[selected(envs)] = start * self.resolution
            if envs is None:  # all envs: fuse in place, no gather of the full maps
                self._integrate(tensordict_reset, slice(None))
            else:
                self._integrate(tensordict_reset[envs], envs)
        self._write_outputs(tensordict_reset)

    def _write_step(
        self, state: MapState, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> None:
        self._integrate(next_tensordict, slice(None))
        self._write_outputs(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = observation_spec.shape
        device = observation_spec.device
        m, f = self.local_size, self.map_size
        observation_spec["m_proj"] = Bounded(
            0, NUM_CLASSES - 1, shape=(*shape, m, m), dtype=torch.uint8, device=device
        )
        observation_spec["m_obstacle"] = Binary(n=m, shape=(*shape, m, m), dtype=torch.bool, device=device)
        observation_spec["m_explored"] = Binary(n=m, shape=(*shape, m, m), dtype=torch.bool, device=device)
        observation_spec["agent_cell"] = Bounded(
            -f, 2 * f, shape=(*shape, 2), dtype=torch.int64, device=device
        )
        observation_spec["agent_local_cell"] = Bounded(
            0, m - 1, shape=(*shape, 2), dtype=torch.int64, device=device
        )
        return observation_spec
