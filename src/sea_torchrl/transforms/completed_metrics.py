"""`CompletedMapMetrics`: CovC and ASCC, the paper's coverage metrics of every env's full completed map."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from sea_torchrl.mapping.confidence_fusion import completed_map
from sea_torchrl.transforms._area_metrics import AreaMetrics, exact_areas
from sea_torchrl.transforms.exploration_metrics import ExplorationMetrics
from sea_torchrl.transforms.full_mapper import ConfidenceAwareFullMapper
from sea_torchrl.transforms.full_maps import env_chunks


@dataclass
class CompletedAreas:
    """Buffers of one env's :class:`CompletedMapMetrics`.

    Attributes:
        areas: (N, 2) float64 m^2, CovC and ASCC.
    """

    areas: torch.Tensor


class CompletedMapMetrics(AreaMetrics):
    """Coverage (CovC) and accurate semantic coverage (ASCC) of each env's full completed map, in m^2.

    Card:

    - in keys: none from the tensordict; it reads the env's full maps
      (:class:`~sea_torchrl.transforms.full_maps.FullMaps`): M_cmplt (M_proj where known, the
      :class:`ConfidenceAwareFullMapper`'s guess elsewhere) and the ground truth the
      :class:`ExplorationMetrics` of the same env built (once, not twice).
    - out keys: ``covc``, ``ascc`` (N, 1) float32 m^2, the projected metrics' functions on M_cmplt: a void
      guess adds no coverage, and ``ascc <= covc``.
    - runs: every step it sees and at reset; place it after the ``ConfidenceAwareFullMapper``, which sits
      after ``ClosedLoopMultiAction``, so it runs once per goal period.
    - state: :class:`CompletedAreas`, recounted over the full maps at every step and reset (the guess map
      changes anywhere in a window each period),
      :data:`~sea_torchrl.transforms.full_maps.FULL_MAP_CHUNK` envs at a time, so the temporaries stay a
      few full maps whatever N.

    Examples:
        >>> import torch
        >>> from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
        >>> from sea_torchrl.envs import add_completion, make_low_level_env
        >>> from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet
        >>> _ = torch.manual_seed(0)
        >>> cfg = RunConfig(env=EnvConfig(num_envs=2, num_scenes=1),
        ...                 mapping=MappingConfig(map_size=256, local_size=64))
        >>> env = add_completion(make_low_level_env(cfg), CompletionNet(), ConfidenceNet())
        >>> td = env.reset()
        >>> bool((td["ascc"] <= td["covc"]).all()), type(env.transform[-1]).__name__
        (True, 'CompletedMapMetrics')
    """

    def __init__(self) -> None:
        super().__init__(out_keys=["covc", "ascc"])

    def _allocate(self, tensordict_reset: TensorDictBase) -> CompletedAreas:
        self.find(ExplorationMetrics)  # the ground truth
        self.find(ConfidenceAwareFullMapper)  # the guess
        n, device = tensordict_reset.batch_size[0], self.maps.labels.device
        return CompletedAreas(areas=torch.zeros(n, 2, dtype=torch.float64, device=device))

    def _recount(self, state: CompletedAreas, envs: torch.Tensor | None) -> None:
        maps = self.maps
        for chunk in env_chunks(len(state.areas), envs, state.areas.device):
            completed = completed_map(maps.projected[chunk], maps.guess[chunk])
            state.areas[chunk] = exact_areas(completed, maps.ground_truth[chunk], maps.resolution)

    def _write_reset(
        self, state: CompletedAreas, tensordict_reset: TensorDictBase, envs: torch.Tensor | None
    ) -> None:
        self._recount(state, envs)
        self._write_areas(state.areas, tensordict_reset)

    def _write_step(
        self, state: CompletedAreas, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> None:
        self._recount(state, None)
        self._write_areas(state.areas, next_tensordict)
