"""What the SemExp-style global policy sees, and the reward it learns from.

:func:`semexp_maps` is the functional core: SemExp's global input (Chaplot et al., 2020), a stack of
``G x G`` channels built from the full maps, here as uint8 levels (0-255) so that a rollout stays small:

==========  =============================================================================================
channels    meaning
==========  =============================================================================================
0-3         local window (the ``M x M`` local map around the agent), max-pooled to ``G``: obstacle,
            explored, visited, the agent's cell
4-7         the whole full map (``F x F``), max-pooled to ``G``: obstacle, explored, visited, the agent's cell
8-47        local window: the fraction of each class 1..40 of M_proj in each pooled block (SemExp's
            semantic channels; class 0, unknown, is 1 - explored and left out)
==========  =============================================================================================

:class:`SemExpMaps` writes it as the observation ``semexp_maps`` once per goal period (appended after
``ClosedLoopMultiAction``); :class:`ExploredAreaReward` replaces the env's ``reward`` with SemExp's
exploration reward: the increase of the explored area of the full map over the period, in m^2, times a
coefficient.

Examples:
    >>> import torch
    >>> f = torch.zeros(1, 8, 8, dtype=torch.bool); f[0, 0, 0] = True         # one obstacle cell
    >>> labels = torch.zeros(1, 8, 8, dtype=torch.uint8); labels[0, 2:4, 2:4] = 5
    >>> maps = semexp_maps(f, f | (labels > 0), torch.zeros_like(f), labels,
    ...                    agent_cell=torch.tensor([[3, 3]]), corner=torch.tensor([[2, 2]]),
    ...                    local_size=4, grid=2)
    >>> maps.shape, maps.dtype
    (torch.Size([1, 48, 2, 2]), torch.uint8)
    >>> maps[0, 4].tolist(), maps[0, 7].tolist()     # full map: obstacle top-left; agent in block (0, 0)
    ([[255, 0], [0, 0]], [[255, 0], [0, 0]])
    >>> maps[0, 8 + 4].tolist()                     # class 5 fills the local window's top-left block
    [[255, 0], [0, 0]]
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch.nn import functional as F
from torchrl.data import Bounded, Composite, Unbounded

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.mapping.crops import crop_at
from sea_torchrl.sac.features import block_class_fractions
from sea_torchrl.transforms.base import EnvTransform, selected

#: Map channels of :func:`semexp_maps` before the semantic ones (local and full: obstacle, explored,
#: visited, agent).
MAP_CHANNELS = 8
#: Channels of :func:`semexp_maps`: the map channels and one per class 1..40.
CHANNELS = MAP_CHANNELS + NUM_CLASSES - 1
#: The uint8 level of 1.0.
LEVELS = 255


def _pool(grid: torch.Tensor, size: int) -> torch.Tensor:
    """(N, H, H) bool -> (N, size, size) float32: max over each block (a block is 1 if any cell is)."""
    return F.max_pool2d(grid[:, None].float(), grid.shape[-1] // size)[:, 0]


def _agent_plane(cell: torch.Tensor, side: int, size: int) -> torch.Tensor:
    """(N, size, size) float32, 1 at the pooled block of ``cell`` (N, 2) ``(row, col)`` on a ``side`` grid."""
    n = cell.shape[0]
    plane = torch.zeros(n, size, size, device=cell.device)
    block = (cell.long() * size // side).clamp(0, size - 1)
    plane[torch.arange(n, device=cell.device), block[:, 0], block[:, 1]] = 1.0
    return plane


def semexp_maps(
    obstacle: torch.Tensor,
    explored: torch.Tensor,
    visited: torch.Tensor,
    labels: torch.Tensor,
    agent_cell: torch.Tensor,
    corner: torch.Tensor,
    local_size: int,
    grid: int,
) -> torch.Tensor:
    """SemExp's global input of each env (module docstring).

    Args:
        obstacle, explored, visited: (N, F, F) bool full maps.
        labels: (N, F, F) uint8, M_proj, 0 = unknown.
        agent_cell: (N, 2) int64 ``(row, col)`` of the agent on the full map.
        corner: (N, 2) int64 full-map cell of the local window's cell (0, 0).
        local_size: M, the local window's side in cells (divisible by ``grid``).
        grid: G, the side of every channel (divides F and M).

    Returns:
        (N, :data:`CHANNELS`, G, G) uint8 levels, 255 = 1.0.
    """
    side = obstacle.shape[-1]
    if side % grid or local_size % grid:
        raise ValueError(f"grid ({grid}) must divide map_size ({side}) and local_size ({local_size})")
    size = (local_size, local_size)
    local = [crop_at(g, corner, size) for g in (obstacle, explored, visited)]
    local_labels = crop_at(labels, corner, size)
    planes = [_pool(g, grid) for g in local]
    planes.append(_agent_plane(agent_cell - corner, local_size, grid))
    planes += [_pool(g, grid) for g in (obstacle, explored, visited)]
    planes.append(_agent_plane(agent_cell, side, grid))
    semantic = block_class_fractions(local_labels, local_size // grid)[:, 1:]
    out = torch.cat([torch.stack(planes, 1), semantic], 1)
    return (out * LEVELS).round().to(torch.uint8)


@dataclass
class _NoState:
    """:class:`SemExpMaps` keeps nothing between steps: it reads the full maps each period."""


class SemExpMaps(EnvTransform):
    """Writes SemExp's global input ``semexp_maps`` from the env's full maps, at reset and once per period.

    Card: in keys ``agent_cell``, ``agent_local_cell`` (N, 2) int64 (from ``SemanticMapping``); reads the full
    maps M_proj, obstacle, explored and visited through :attr:`maps`; out key ``semexp_maps``
    (N, :data:`CHANNELS`, G, G) uint8 (:func:`semexp_maps`). No state. Append it after
    ``ClosedLoopMultiAction`` so that it runs once per goal period, not at every low-level step.

    Args:
        grid: G, the side of every channel (divides ``mapping.map_size`` and ``mapping.local_size``).
        local_size: M, the local window (``mapping.local_size``).
    """

    def __init__(self, grid: int, local_size: int) -> None:
        super().__init__(in_keys=["agent_cell", "agent_local_cell"], out_keys=["semexp_maps"])
        self.grid, self.local_size = grid, local_size

    def _allocate(self, tensordict_reset: TensorDictBase) -> _NoState:
        return _NoState()

    def _write(self, td: TensorDictBase) -> None:
        maps = self.maps
        if maps is None or maps.labels is None:
            raise RuntimeError("SemExpMaps needs a SemanticMapping before it in the same TransformedEnv")
        cell = td["agent_cell"].long()
        corner = cell - td["agent_local_cell"].long()
        td.set("semexp_maps", semexp_maps(maps.obstacle, maps.explored, maps.visited, maps.labels, cell,
                                          corner, self.local_size, self.grid))

    def _write_reset(self, state: _NoState, tensordict_reset: TensorDictBase, envs) -> None:
        self._write(tensordict_reset)

    def _write_step(self, state: _NoState, tensordict: TensorDictBase, next_td: TensorDictBase) -> None:
        self._write(next_td)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, CHANNELS, self.grid, self.grid)
        observation_spec["semexp_maps"] = Bounded(0, LEVELS, shape=shape, dtype=torch.uint8,
                                                  device=observation_spec.device)
        return observation_spec


def increase_reward(before: torch.Tensor, after: torch.Tensor, coeff: float) -> torch.Tensor:
    """The reward of an increase: ``coeff * (after - before)``, running totals (N,) float64 (SemExp's: the
    explored area, m^2) -> (N, 1) float32.

    Examples:
        >>> increase_reward(torch.tensor([1.0, 4.0]), torch.tensor([3.5, 4.0]), coeff=0.02)
        tensor([[0.0500],
                [0.0000]])
    """
    return (coeff * (after - before)).to(torch.float32)[:, None]


@dataclass
class _Total:
    """Per-env state of an :class:`IncreaseReward`: (N,) float64, the running total at the last decision."""

    total: torch.Tensor


class IncreaseReward(EnvTransform):
    """Replaces ``reward`` with ``coeff`` times the goal period's increase of a per-env running total
    (:meth:`_totals`, (N,) float64): SemExp's explored area (:class:`ExploredAreaReward`), the impact
    baseline's summed impact.

    Card: writes ``reward`` (N, 1) float32 (overwriting the env's) and ``term`` (N, 1), the same value. State:
    each env's total at its last decision. Append it after ``ClosedLoopMultiAction`` (and after the env's own
    reward): a step is then a goal period.

    Args:
        coeff: reward units per unit of the total.
        term: the key the reward is also written under (``r_explore``, ``r_impact``).
        in_keys: the keys :meth:`_totals` reads.
    """

    def __init__(self, coeff: float, term: str, in_keys: list[str] | None = None) -> None:
        super().__init__(in_keys=in_keys or [], out_keys=["reward", term])
        self.coeff, self.term = coeff, term

    def _totals(self, td: TensorDictBase) -> torch.Tensor:
        """(N,) float64 each env's running total after the step (or at the reset) of ``td``."""
        raise NotImplementedError

    def _allocate(self, tensordict_reset: TensorDictBase) -> _Total:
        return _Total(torch.zeros(tensordict_reset.batch_size[0], dtype=torch.float64))

    def _write_reset(self, state: _Total, tensordict_reset: TensorDictBase, envs) -> None:
        state.total[selected(envs)] = self._totals(tensordict_reset)[selected(envs)].to(state.total.device)
        tensordict_reset.set(self.term, torch.zeros(tensordict_reset.batch_size[0], 1,
                                                    device=tensordict_reset.device))

    def _write_step(self, state: _Total, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> None:
        total = self._totals(next_tensordict).to(state.total.device)
        reward = increase_reward(state.total, total, self.coeff)
        state.total.copy_(total)
        next_tensordict.set("reward", reward.to(next_tensordict.device))
        next_tensordict.set(self.term, reward.to(next_tensordict.device))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.term] = Unbounded(shape=(*observation_spec.shape, 1), dtype=torch.float32,
                                                device=observation_spec.device)
        return observation_spec


class ExploredAreaReward(IncreaseReward):
    """Replaces ``reward`` with SemExp's: the increase of the full map's explored area, m^2, times ``coeff``.

    Card: reads the full ``explored`` map through :attr:`maps`; writes ``reward`` (N, 1) float32 (overwriting
    the env's) and ``r_explore`` (N, 1), the same value (:class:`IncreaseReward`). State: each env's explored
    area after its last step.

    Args:
        coeff: reward units per m^2 (SemExp's ``intrinsic_rew_coeff``: 0.02).
    """

    def __init__(self, coeff: float) -> None:
        super().__init__(coeff, "r_explore")

    def _totals(self, td: TensorDictBase) -> torch.Tensor:
        maps = self.maps
        if maps is None or maps.explored is None:
            raise RuntimeError(
                "ExploredAreaReward needs a SemanticMapping before it in the same TransformedEnv"
            )
        return maps.explored.sum((1, 2)).double() * maps.resolution**2
