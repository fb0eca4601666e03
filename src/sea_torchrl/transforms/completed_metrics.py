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
        score: (N, F, F) uint8 with ``change_radius``: each cell's last counted state of M_cmplt, 0 unknown,
            1 known but wrong (or void truth), 2 known and right; None without it.
        counts: (N, 2) int64 cells, ``score >= 1`` and ``score == 2`` (CovC and ASCC in cells).
        last_cell: (N, 2) int64, each env's agent cell when last counted.
    """

    areas: torch.Tensor
    score: torch.Tensor | None = None
    counts: torch.Tensor | None = None
    last_cell: torch.Tensor | None = None


def cell_scores(completed: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """(..., H, W) uint8: 0 where ``completed`` is unknown, 2 where it equals a non-void truth, else 1.

    ``(score >= 1).sum()`` is CovC in cells and ``(score == 2).sum()`` ASCC, the functions of
    :func:`~sea_torchrl.transforms._area_metrics.exact_areas`.

    Examples:
        >>> u8 = torch.uint8
        >>> cell_scores(torch.tensor([[0, 3, 3, 4]], dtype=u8), torch.tensor([[3, 3, 0, 3]], dtype=u8))
        tensor([[0, 2, 1, 1]], dtype=torch.uint8)
    """
    known = completed != 0
    right = known & (completed == truth) & (truth != 0)
    return known.to(torch.uint8) + right.to(torch.uint8)


def change_box(
    last: torch.Tensor, now: torch.Tensor, radius: int, size: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The box of cells that a period can have changed, per env: ``(low, high)`` (N, 2) int64, high exclusive.

    Every cell written during the period lies within ``radius`` cells (Chebyshev) of some agent position of
    the period, and every such position within ``travel`` of both the start and the end cell; the caller
    folds both into ``radius`` as ``travel + reach``, so the box is the intersection of the two squares of
    half side ``radius`` around ``last`` and ``now``, clipped to the ``size x size`` map.

    Examples:
        >>> change_box(torch.tensor([[10, 10]]), torch.tensor([[12, 10]]), 3, 100)
        (tensor([[9, 7]]), tensor([[14, 14]]))
    """
    low = (torch.maximum(last, now) - radius).clamp(0, size)
    high = (torch.minimum(last, now) + radius + 1).clamp(0, size)
    return low, torch.maximum(high, low)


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
    - state: :class:`CompletedAreas`. Without ``change_radius``, recounted over the full maps at every
      step and reset, :data:`~sea_torchrl.transforms.full_maps.FULL_MAP_CHUNK` envs at a time. With it,
      counted over the full maps at reset only; at a step, only the cells of :func:`change_box` (where the
      period's mapping and fusion can have written) are rescored against a per-cell score map, and the
      counts move by the difference: the same numbers as the recount (a test walks episodes and compares),
      for a box of about (2 * radius)^2 cells instead of F^2.

    Args:
        change_radius: cells, Chebyshev, from the agent's cells at the start and at the end of a period
            within which everything the period wrote lies: the period's travel (goal_period x forward step)
            plus the mapping window's half side (:func:`~sea_torchrl.envs.completion_change_radius`). None:
            recount over the full maps at every step.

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

    def __init__(self, change_radius: int | None = None) -> None:
        super().__init__(in_keys=None if change_radius is None else ["agent_cell"], out_keys=["covc", "ascc"])
        if change_radius is not None and (
            isinstance(change_radius, bool) or not isinstance(change_radius, int) or change_radius < 0
        ):
            raise ValueError(f"change_radius must be None or an int >= 0 (cells); got {change_radius!r}")
        self.change_radius = change_radius

    def _allocate(self, tensordict_reset: TensorDictBase) -> CompletedAreas:
        self.find(ExplorationMetrics)  # the ground truth
        self.find(ConfidenceAwareFullMapper)  # the guess
        n, device = tensordict_reset.batch_size[0], self.maps.labels.device
        state = CompletedAreas(areas=torch.zeros(n, 2, dtype=torch.float64, device=device))
        if self.change_radius is not None:
            state.score = torch.zeros_like(self.maps.labels)
            state.counts = torch.zeros(n, 2, dtype=torch.int64, device=device)
            state.last_cell = torch.zeros(n, 2, dtype=torch.int64, device=device)
        return state

    def _needs_new_state(self, state: CompletedAreas, tensordict_reset: TensorDictBase) -> bool:
        return state.score is not None and state.score.shape != self.maps.labels.shape

    def _recount(self, state: CompletedAreas, envs: torch.Tensor | None) -> None:
        maps = self.maps
        for chunk in env_chunks(len(state.areas), envs, state.areas.device):
            completed = completed_map(maps.projected[chunk], maps.guess[chunk])
            if state.score is None:
                state.areas[chunk] = exact_areas(completed, maps.ground_truth[chunk], maps.resolution)
                continue
            score = cell_scores(completed, maps.ground_truth[chunk])
            state.score[chunk] = score
            state.counts[chunk, 0] = torch.count_nonzero(score, dim=(-2, -1))
            state.counts[chunk, 1] = torch.count_nonzero(score == 2, dim=(-2, -1))
        if state.score is not None:
            state.areas.copy_(state.counts.double() * maps.resolution**2)

    def _rescore_boxes(self, state: CompletedAreas, cell: torch.Tensor) -> None:
        """Rescore the cells of each env's :func:`change_box` and move the counts by the difference."""
        maps = self.maps
        projected, guess, truth = maps.projected, maps.guess, maps.ground_truth
        low, high = change_box(state.last_cell, cell, self.change_radius, projected.shape[-1])
        for i, ((r0, c0), (r1, c1)) in enumerate(zip(low.tolist(), high.tolist(), strict=True)):
            if r1 <= r0 or c1 <= c0:
                continue
            box = (i, slice(r0, r1), slice(c0, c1))
            score = cell_scores(completed_map(projected[box][None], guess[box][None])[0], truth[box])
            old = state.score[box]
            state.counts[i, 0] += int(torch.count_nonzero(score)) - int(torch.count_nonzero(old))
            state.counts[i, 1] += int(torch.count_nonzero(score == 2)) - int(torch.count_nonzero(old == 2))
            old.copy_(score)
        state.last_cell.copy_(cell)
        state.areas.copy_(state.counts.double() * maps.resolution**2)

    def _write_reset(
        self, state: CompletedAreas, tensordict_reset: TensorDictBase, envs: torch.Tensor | None
    ) -> None:
        self._recount(state, envs)
        if state.last_cell is not None:
            cell = tensordict_reset.get("agent_cell").to(state.last_cell.device)
            if envs is None:
                state.last_cell.copy_(cell)
            else:
                state.last_cell[envs] = cell[envs]
        self._write_areas(state.areas, tensordict_reset)

    def _write_step(
        self, state: CompletedAreas, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> None:
        if state.score is None:
            self._recount(state, None)
        else:
            self._rescore_boxes(state, next_tensordict.get("agent_cell").to(state.last_cell.device))
        self._write_areas(state.areas, next_tensordict)
