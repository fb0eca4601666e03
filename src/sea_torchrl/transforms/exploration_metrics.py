"""`ExplorationMetrics`: the paper's coverage metrics of every env's maps, written into each transition."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Compose, EnvBase, Transform, TransformedEnv

from sea_torchrl.mapping.confidence_fusion import completed_map
from sea_torchrl.mapping.metrics import (
    accurate_semantic_coverage,
    area_of,
    coverage_area,
    coverage_deltas,
    ground_truth_in_map_frame,
)
from sea_torchrl.masks import reset_envs
from sea_torchrl.transforms.env_state import EnvState
from sea_torchrl.transforms.semantic_mapping import SemanticMapping


@dataclass
class MetricsState:
    """Buffers of one env's :class:`ExplorationMetrics`.

    Attributes:
        ground_truth: (N, F, F) uint8, each env's ground truth in its map frame; None for the completed-map
            metrics, which read the projected metrics' ground truth.
        areas: (N, 2) float64 m^2, running CovP and ASCP (CovC and ASCC for the completed map).
        scratch: (N * S * S,) int32 work buffer of :func:`coverage_deltas`.
    """

    ground_truth: torch.Tensor | None
    areas: torch.Tensor
    scratch: torch.Tensor | None = None


#: Envs handled together when a reset rebuilds ground truths and recounts maps (bounds its peak memory).
RESET_CHUNK = 4

#: What an :class:`ExplorationMetrics` measures, and the keys it writes for it.
SOURCES = {"projected": ("covp", "ascp"), "completed": ("covc", "ascc")}


def find_transform(
    container: EnvBase | Transform | None,
    cls: type[Transform],
    where: Callable[[Transform], bool] | None = None,
) -> Transform | None:
    """The first transform of type ``cls`` (and satisfying ``where``) in a TransformedEnv or Compose,
    searching nested Composes."""
    if isinstance(container, TransformedEnv):
        container = container.transform
    if isinstance(container, cls) and (where is None or where(container)):
        return container
    if isinstance(container, Compose):
        for t in container.transforms:
            found = find_transform(t, cls, where)
            if found is not None:
                return found
    return None


class ExplorationMetrics(Transform):
    """Coverage and accurate semantic coverage of the full projected (CovP, ASCP) or completed (CovC, ASCC)
    map, per env, in m^2.

    Card (``source="projected"``, the default):

    - in keys: none; it reads the :class:`SemanticMapping` of the same env (its full map M_proj and origin)
      and the base env's ground truth (``scenes``, ``scene_idx``).
    - out keys: ``covp`` (N, 1) float32 m^2, area of known cells of M_proj; ``ascp`` (N, 1) float32 m^2,
      area of cells whose label equals the ground-truth class (void excluded).
    - runs: every step it sees and at reset; place it after :class:`SemanticMapping`.
    - state: the ground truth of each env in its map frame, (N, F, F) uint8, rebuilt for reset envs; the
      running areas (N,) float64 m^2, counted exactly over the full map at reset and then updated from the
      cells each step's fusion wrote (:func:`~sea_torchrl.mapping.metrics.coverage_deltas`, with the
      ``backend`` of the :class:`SemanticMapping`), so a step costs what the frame touched, not the megabytes
      of a full map.

    Card (``source="completed"``):

    - in keys: none; it reads M_cmplt (``ConfidenceAwareFullMapper.completed``: M_proj where known, the
      confidence-aware guess elsewhere) and the ground truth of the projected-map ``ExplorationMetrics`` of
      the same env (built once, not twice).
    - out keys: ``covc``, ``ascc`` (N, 1) float32 m^2, the same functions on M_cmplt: a void guess adds no
      coverage, and ``ascc <= covc``.
    - runs: every step it sees and at reset; place it after the ``ConfidenceAwareFullMapper``, which sits
      after ``ClosedLoopMultiAction``, so it runs once per goal period.
    - state: the areas (N, 2) float64 m^2, recounted over the full maps at every step and reset (the guess
      map changes anywhere in a window each period), :data:`RESET_CHUNK` envs at a time, so the temporaries
      stay a few full maps whatever N.

    Args:
        source: ``"projected"`` (CovP, ASCP) or ``"completed"`` (CovC, ASCC).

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

    def __init__(self, source: str = "projected") -> None:
        if source not in SOURCES:
            raise ValueError(f"source must be one of {tuple(SOURCES)}; got {source!r}")
        super().__init__(in_keys=[], out_keys=list(SOURCES[source]))
        self.source = source
        self._env_state = EnvState()

    @property
    def _state(self) -> MetricsState | None:
        return self._env_state.get(self)

    @property
    def ground_truth(self) -> torch.Tensor | None:
        """(N, F, F) uint8 ground truth of each env in its map frame (None before the first reset)."""
        if self._state is None:
            return None
        if self.source == "completed":
            return self._projected_metrics().ground_truth
        return self._state.ground_truth

    @property
    def areas(self) -> torch.Tensor | None:
        """(N, 2) float64 m^2, the running CovP and ASCP (CovC and ASCC for ``source="completed"``)."""
        return None if self._state is None else self._state.areas

    def _mapping(self) -> SemanticMapping:
        mapping = find_transform(self.container, SemanticMapping)
        if mapping is None or mapping.state is None:
            raise RuntimeError(
                "ExplorationMetrics needs a SemanticMapping before it in the same TransformedEnv"
            )
        return mapping

    def _projected_metrics(self) -> ExplorationMetrics:
        found = find_transform(self.container, ExplorationMetrics, where=lambda t: t.source == "projected")
        if found is None or found.ground_truth is None:
            raise RuntimeError(
                "ExplorationMetrics(source='completed') reuses the ground truth of an "
                "ExplorationMetrics(source='projected') before it in the same TransformedEnv"
            )
        return found

    def _full_mapper(self) -> Transform:
        # Imported here: full_mapper imports find_transform from this module.
        from sea_torchrl.transforms.full_mapper import ConfidenceAwareFullMapper

        mapper = find_transform(self.container, ConfidenceAwareFullMapper)
        if mapper is None or mapper.state is None:
            raise RuntimeError(
                "ExplorationMetrics(source='completed') needs a ConfidenceAwareFullMapper before it in the "
                "same TransformedEnv"
            )
        return mapper

    def _write(self, out: TensorDictBase) -> TensorDictBase:
        cov, asc = self.out_keys
        out.set(cov, self.areas[:, :1].to(torch.float32))
        out.set(asc, self.areas[:, 1:].to(torch.float32))
        return out

    def recount(self, envs: torch.Tensor) -> None:
        """Exact areas of ``envs`` from their full maps (what the running areas must always equal)."""
        mapping = self._mapping()
        labels, res = mapping.state.labels[envs], mapping.resolution
        if self.source == "completed":
            labels = completed_map(labels, self._full_mapper().state.guess[envs])
        self.areas[envs, 0] = coverage_area(labels, res).double()
        self.areas[envs, 1] = accurate_semantic_coverage(labels, self.ground_truth[envs], res).double()

    def _recount_all(self, envs: torch.Tensor) -> None:
        for chunk in envs.split(RESET_CHUNK):  # a few full-map temporaries at a time
            self.recount(chunk)

    def _reset_completed(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        labels = self._mapping().state.labels
        n, device = labels.shape[0], labels.device
        if self._state is None or self._state.areas.shape[0] != n:
            areas = torch.zeros(n, 2, dtype=torch.float64, device=device)
            self._env_state.set(self, MetricsState(ground_truth=None, areas=areas))
            envs = torch.arange(n, device=device)
        else:
            envs = reset_envs(tensordict, n, device)
        self._recount_all(envs)
        return self._write(tensordict_reset)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.source == "completed":
            return self._reset_completed(tensordict, tensordict_reset)
        mapping = self._mapping()
        base = self.container.base_env
        n, f = tensordict_reset.batch_size[0], mapping.map_size
        device = mapping.state.labels.device
        if self._state is None or self._state.ground_truth.shape[0] != n:
            self._env_state.set(
                self,
                MetricsState(
                    ground_truth=torch.zeros(n, f, f, dtype=torch.uint8, device=device),
                    areas=torch.zeros(n, 2, dtype=torch.float64, device=device),
                ),
            )
            envs = torch.arange(n, device=device)
        else:
            envs = reset_envs(tensordict, n, device)
        # A few envs at a time: placing a ground truth and recounting a map make full-map temporaries (the
        # gather indices alone are 8 bytes per cell), which for 64 envs at once would be gigabytes.
        for chunk in envs.split(RESET_CHUNK):
            scenes = base.scenes
            idx = base.scene_idx[chunk]
            self.ground_truth[chunk] = ground_truth_in_map_frame(
                scenes.semantic[idx],
                mapping.state.origin[chunk],
                mapping.resolution,
                f,
                sizes=scenes.size[idx],
            )
            self.recount(chunk)
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self.source == "completed":
            self._recount_all(torch.arange(self.areas.shape[0], device=self.areas.device))
            return self._write(next_tensordict)
        mapping = self._mapping()
        state = self._state
        frame, fused = mapping.state.last_update
        if state.scratch is None or state.scratch.numel() < frame.corner.shape[0] * frame.size**2:
            state.scratch = torch.empty(
                frame.corner.shape[0] * frame.size**2, dtype=torch.int32, device=fused.target.device
            )
        known, correct = coverage_deltas(
            fused, state.ground_truth, frame.corner, frame.size, state.scratch, mapping.backend
        )
        res = mapping.resolution
        self.areas[:, 0] += area_of(known, res).double()
        self.areas[:, 1] += area_of(correct, res).double()
        return self._write(next_tensordict)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("ExplorationMetrics reads env state: use it inside a TransformedEnv, not on data")

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape, device = observation_spec.shape, observation_spec.device
        for key in self.out_keys:
            observation_spec[key] = Unbounded(shape=(*shape, 1), dtype=torch.float32, device=device)
        return observation_spec
