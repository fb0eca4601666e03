"""The impact reward: how much each low-level step changes the learned feature of the view, divided by the
square root of how often the agent has stood in that 25 cm cell this episode (Bigazzi et al., 2022, their
grid-count variant).

:func:`impact_reward` is the functional core. Two transforms put it in a :func:`~sea_torchrl.envs.make_env`
pipeline (:func:`add_impact_reward`):

- :class:`ImpactTracker`, *inside* the goal period (inserted before ``ClosedLoopMultiAction``, so it runs at
  every low-level step): per step ``||phi(depth_t+1) - phi(depth_t)|| / sqrt(N(cell_t+1))``, summed into
  ``impact_total`` since the episode's start; it also hands every transition to an :class:`TransitionStore`
  for ``phi``'s training (:mod:`~sea_torchrl.baselines.impact.dynamics`);
- :class:`ImpactReward`, after the period: ``reward`` = ``coeff`` times the period's increase of
  ``impact_total``, the impact of the period's low-level steps.

Examples:
    >>> import torch
    >>> impact_reward(torch.zeros(2, 2), torch.tensor([[3.0, 4.0], [3.0, 4.0]]), torch.tensor([1, 4]))
    tensor([5.0000, 2.5000])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import ClosedLoopMultiAction, TransformedEnv

from sea_torchrl.baselines.impact.dynamics import ImpactDynamics, depth_frames
from sea_torchrl.baselines.semexp.observation import IncreaseReward
from sea_torchrl.transforms.base import EnvTransform, selected
from sea_torchrl.transforms.semantic_mapping import SemanticMapping


def impact_reward(before: torch.Tensor, after: torch.Tensor, visits: torch.Tensor) -> torch.Tensor:
    """(N,) float32 impact of N steps: the Euclidean distance between the features (N, D) ``before`` and
    ``after`` divided by the square root of ``visits`` (N,), the visits of the cell reached, this one
    included (>= 1)."""
    return (after - before).norm(dim=-1) / visits.to(after.dtype).sqrt()


class TransitionStore:
    """The low-level transitions ``(frame_t, action_t, frame_t+1)`` of one rollout, for ``phi``'s training:
    :class:`ImpactTracker` adds, the learner reads them all, then clears (so a rollout boundary holds no
    transition: a resumed run trains on what an uninterrupted one would)."""

    def __init__(self) -> None:
        self.before: list[torch.Tensor] = []
        self.action: list[torch.Tensor] = []
        self.after: list[torch.Tensor] = []

    def add(self, before: torch.Tensor, action: torch.Tensor, after: torch.Tensor) -> None:
        """Keep a copy of one batch of N transitions: frames (N, 1, f, f) float32, ``action`` (N,) int64
        (copies: the tracker overwrites its frame buffer in place at the next step)."""
        self.before.append(before.detach().to("cpu", copy=True))
        self.action.append(action.detach().to("cpu", torch.int64, copy=True).reshape(-1))
        self.after.append(after.detach().to("cpu", copy=True))

    def __len__(self) -> int:
        return sum(a.numel() for a in self.action)

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Every kept transition: frames before (T, 1, f, f), actions (T,), frames after."""
        return torch.cat(self.before), torch.cat(self.action), torch.cat(self.after)

    def clear(self) -> None:
        self.before.clear()
        self.action.clear()
        self.after.clear()


@dataclass
class _Tracks:
    """Per-env state of :class:`ImpactTracker` (N envs)."""

    frames: torch.Tensor  # (N, 1, f, f) float32 the pooled depth of the last step
    visits: torch.Tensor  # (N, C, C) int32 visits of each count cell this episode
    total: torch.Tensor  # (N,) float32 impact since the episode's start


class ImpactTracker(EnvTransform):
    """Sums each env's impact per low-level step into ``impact_total`` (module docstring).

    Card: in keys ``depth`` (N, 1, h, w) float32 metres, ``agent_cell`` (N, 2) int64 full-map cell (from
    ``SemanticMapping``) and the low-level ``action`` (N,) int64; out key ``impact_total`` (N, 1) float32.
    State: each env's last pooled depth frame, its visit counts over ``cell_size`` cells of the full map and
    its total. Goes before ``ClosedLoopMultiAction`` (:func:`add_impact_reward`).

    Args:
        dynamics: ``phi`` (shared with the learner that trains it; read under ``no_grad`` here).
        store: where each step's transitions go (None: not kept).
        resolution: metres per full-map cell; map_size: the full map's side in cells.
        cell_size: side of the visit-count cells, metres (Bigazzi et al.: 0.25).
        frame: side of the pooled depth frame ``phi`` reads; max_depth: the camera's range, metres.
    """

    def __init__(self, dynamics: ImpactDynamics, store: TransitionStore | None, resolution: float,
                 map_size: int, cell_size: float = 0.25, frame: int = 32, max_depth: float = 5.0) -> None:
        # in keys: read at reset and step; the low-level action too, at steps only (a reset has none)
        super().__init__(in_keys=["depth", "agent_cell"], out_keys=["impact_total"])
        self.dynamics, self.store = dynamics, store
        self.scale = resolution / cell_size  # count cells per full-map cell
        self.cells = math.ceil(map_size * self.scale)
        self.frame, self.max_depth = frame, max_depth

    def _frames(self, td: TensorDictBase) -> torch.Tensor:
        return depth_frames(td["depth"].float(), self.frame, self.max_depth)

    def _visit(self, state: _Tracks, agent_cell: torch.Tensor, envs: torch.Tensor | slice) -> torch.Tensor:
        """Count a visit of each env of ``envs`` at its cell; the visits of those cells, this one included."""
        cell = (agent_cell[envs].float() * self.scale).long().clamp_(0, self.cells - 1)
        rows = torch.arange(state.visits.shape[0], device=cell.device)[envs]
        state.visits[rows, cell[:, 0], cell[:, 1]] += 1
        return state.visits[rows, cell[:, 0], cell[:, 1]]

    def _allocate(self, tensordict_reset: TensorDictBase) -> _Tracks:
        n, dev = tensordict_reset.batch_size[0], tensordict_reset.device
        return _Tracks(torch.zeros(n, 1, self.frame, self.frame, device=dev),
                       torch.zeros(n, self.cells, self.cells, dtype=torch.int32, device=dev),
                       torch.zeros(n, device=dev))

    def _write_reset(self, state: _Tracks, tensordict_reset: TensorDictBase, envs) -> None:
        rows = selected(envs)
        state.frames[rows] = self._frames(tensordict_reset)[rows]
        state.visits[rows] = 0
        state.total[rows] = 0.0
        self._visit(state, tensordict_reset["agent_cell"], rows)  # the start cell is visited
        tensordict_reset.set("impact_total", state.total[:, None].clone())

    def _write_step(self, state: _Tracks, tensordict: TensorDictBase, next_tensordict: TensorDictBase,
                    ) -> None:
        after = self._frames(next_tensordict)
        visits = self._visit(state, next_tensordict["agent_cell"], slice(None))
        with torch.no_grad():
            phi = self.dynamics.features(torch.cat([state.frames, after]))
        n = after.shape[0]
        state.total += impact_reward(phi[:n], phi[n:], visits)
        if self.store is not None:
            self.store.add(state.frames, tensordict["action"], after)
        state.frames.copy_(after)
        next_tensordict.set("impact_total", state.total[:, None].clone())

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec["impact_total"] = Unbounded(shape=(*observation_spec.shape, 1), dtype=torch.float32,
                                                     device=observation_spec.device)
        return observation_spec


class ImpactReward(IncreaseReward):
    """Replaces ``reward`` with ``coeff`` times the period's increase of ``impact_total``.

    Card: in key ``impact_total`` (N, 1) (from :class:`ImpactTracker`); writes ``reward`` (N, 1) float32
    (overwriting the env's) and ``r_impact`` (N, 1), the same value (the semexp baseline's
    :class:`~sea_torchrl.baselines.semexp.observation.IncreaseReward`). Append it after
    ``ClosedLoopMultiAction``: a step is then a goal period.

    Args:
        coeff: reward units per unit of impact.
    """

    def __init__(self, coeff: float) -> None:
        super().__init__(coeff, "r_impact", in_keys=["impact_total"])

    def _totals(self, td: TensorDictBase) -> torch.Tensor:
        return td["impact_total"][:, 0].double()


def add_impact_reward(env: TransformedEnv, dynamics: ImpactDynamics, store: TransitionStore | None,
                      coeff: float, cell_size: float, frame: int) -> TransformedEnv:
    """Put the impact reward into a :func:`~sea_torchrl.envs.make_env` pipeline (in place; returned):
    :class:`ImpactTracker` just before its ``ClosedLoopMultiAction``, :class:`ImpactReward` at the end.

    Raises:
        ValueError: the pipeline has no ``SemanticMapping`` or no ``ClosedLoopMultiAction``.
    """
    transforms = list(env.transform)
    index = next((i for i, t in enumerate(transforms) if isinstance(t, ClosedLoopMultiAction)), None)
    mapping = next((t for t in transforms if isinstance(t, SemanticMapping)), None)
    if index is None or mapping is None:
        raise ValueError("add_impact_reward needs make_env's SemanticMapping and ClosedLoopMultiAction")
    tracker = ImpactTracker(dynamics, store, mapping.resolution, mapping.map_size, cell_size, frame,
                            env.base_env.camera.max_depth)
    env.insert_transform(index, tracker)
    env.append_transform(ImpactReward(coeff))
    return env


__all__ = ["ImpactReward", "ImpactTracker", "TransitionStore", "add_impact_reward", "impact_reward"]
