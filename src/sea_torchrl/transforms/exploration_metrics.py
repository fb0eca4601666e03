"""`ExplorationMetrics`: CovP and ASCP, the paper's coverage metrics of every env's full projected map."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from sea_torchrl.mapping.metrics import area_of, coverage_deltas, ground_truth_in_map_frame
from sea_torchrl.sim.scene import Scene, SceneTensors
from sea_torchrl.transforms._area_metrics import AreaMetrics, exact_areas
from sea_torchrl.transforms.full_maps import env_chunks
from sea_torchrl.transforms.semantic_mapping import SemanticMapping


@dataclass
class MetricsState:
    """Buffers of one env's :class:`ExplorationMetrics`.

    Attributes:
        ground_truth: (N, F, F) uint8, each env's ground truth in its map frame (published as
            :attr:`FullMaps.ground_truth <sea_torchrl.transforms.full_maps.FullMaps.ground_truth>`).
        areas: (N, 2) float64 m^2, the running CovP and ASCP.
        scratch: (N * S * S,) int32 work buffer of :func:`~sea_torchrl.mapping.metrics.coverage_deltas`.
    """

    ground_truth: torch.Tensor
    areas: torch.Tensor
    scratch: torch.Tensor | None = None


class ExplorationMetrics(AreaMetrics):
    """Coverage (CovP) and accurate semantic coverage (ASCP) of each env's full projected map, in m^2.

    Card:

    - in keys: ``scene_idx`` (N,) int64, each env's scene in the pool (at reset, to place its ground truth);
      and the full map M_proj of the :class:`SemanticMapping` before it in the same env (its
      :class:`~sea_torchrl.transforms.full_maps.FullMaps` and the cells its last fusion wrote).
    - out keys: ``covp`` (N, 1) float32 m^2, area of known cells of M_proj; ``ascp`` (N, 1) float32 m^2, area
      of cells whose label equals the ground-truth class (void excluded).
    - runs: every step it sees and at reset; place it after :class:`SemanticMapping`.
    - state: :class:`MetricsState`, the ground truth of each env in its map frame, (N, F, F) uint8, rebuilt
      for reset envs and published on the env's ``FullMaps``; the running areas (N, 2) float64 m^2, counted
      exactly over the full map at reset and then updated from the cells each step's fusion wrote
      (:func:`~sea_torchrl.mapping.metrics.coverage_deltas`, with the ``backend`` of the
      :class:`SemanticMapping`), so a step costs what the frame touched, not the megabytes of a full map.

    Args:
        scenes: the scene pool that ``scene_idx`` indexes; None takes the base env's ``scenes`` (the
            simulator's). A ``SerialEnv`` / ``ParallelEnv`` has none: pass the pool its sub-envs share.

    Examples:
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from sea_torchrl.camera import Camera
        >>> from sea_torchrl.sim.env import IndoorExplorationEnv
        >>> from sea_torchrl.sim.scenes import load_split
        >>> scenes = load_split("train", 1)
        >>> env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=2), Compose(
        ...     SemanticMapping(Camera(), scenes[0].resolution), ExplorationMetrics()))
        >>> td = env.rollout(3)
        >>> bool((td["next", "ascp"] <= td["next", "covp"]).all())
        True
    """

    def __init__(self, scenes: SceneTensors | Sequence[Scene] | None = None) -> None:
        super().__init__(in_keys=["scene_idx"], out_keys=["covp", "ascp"])
        if scenes is not None and not isinstance(scenes, SceneTensors):
            if isinstance(scenes, str) or not all(isinstance(s, Scene) for s in scenes):
                raise TypeError(
                    f"scenes must be a SceneTensors or a sequence of Scene; got {type(scenes).__name__}"
                )
            scenes = SceneTensors.stack(list(scenes))
        self.scenes = scenes

    def _scene_pool(self) -> SceneTensors:
        scenes = self.scenes if self.scenes is not None else getattr(self._require_env(), "scenes", None)
        if not isinstance(scenes, SceneTensors):
            raise RuntimeError(
                f"ExplorationMetrics over a {type(self._require_env()).__name__} needs scenes=: the scene "
                "pool its scene_idx indexes (the base env has no .scenes)"
            )
        return scenes

    def exact_areas(self, envs: torch.Tensor) -> torch.Tensor:
        """(len(envs), 2) float64 m^2: CovP and ASCP of ``envs`` counted over their full maps (what the
        running areas must always equal)."""
        maps = self.maps
        return exact_areas(maps.labels[envs], maps.ground_truth[envs], maps.resolution)

    # ---------------------------------------------------------------------------------------------- hooks
    def _allocate(self, tensordict_reset: TensorDictBase) -> MetricsState:
        labels = self.find(SemanticMapping).maps.labels
        n, f = tensordict_reset.batch_size[0], labels.shape[-1]
        state = MetricsState(
            ground_truth=torch.zeros(n, f, f, dtype=torch.uint8, device=labels.device),
            areas=torch.zeros(n, 2, dtype=torch.float64, device=labels.device),
        )
        self._publish(ground_truth=state.ground_truth)
        return state

    def _write_reset(
        self, state: MetricsState, tensordict_reset: TensorDictBase, envs: torch.Tensor | None
    ) -> None:
        maps, scenes = self.maps, self._scene_pool()
        scene_idx = tensordict_reset.get("scene_idx")
        device = state.areas.device
        for chunk in env_chunks(len(state.areas), envs, device):
            idx = scene_idx[chunk].to(scenes.semantic.device)  # the pool may live on another device
            state.ground_truth[chunk] = ground_truth_in_map_frame(
                scenes.semantic[idx].to(device), maps.origin[chunk], maps.resolution, maps.labels.shape[-1],
                sizes=scenes.size[idx].to(device),
            )
            state.areas[chunk] = self.exact_areas(chunk)
        self._write_areas(state.areas, tensordict_reset)

    def _write_step(
        self, state: MetricsState, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> None:
        mapping = self.find(SemanticMapping)
        frame, fused = mapping.state.last_update
        if state.scratch is None or state.scratch.numel() < frame.corner.shape[0] * frame.size**2:
            state.scratch = torch.empty(
                frame.corner.shape[0] * frame.size**2, dtype=torch.int32, device=fused.target.device
            )
        known, correct = coverage_deltas(
            fused, state.ground_truth, frame.corner, frame.size, state.scratch, mapping.backend
        )
        state.areas[:, 0] += area_of(known, mapping.resolution).double()
        state.areas[:, 1] += area_of(correct, mapping.resolution).double()
        self._write_areas(state.areas, next_tensordict)
