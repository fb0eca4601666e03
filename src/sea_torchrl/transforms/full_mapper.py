"""`ConfidenceAwareFullMapper`: the full confidence and completed maps M_conf, M_cmplt per env (SEA III.D)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from sea_torchrl.mapping.confidence_fusion import fuse_confidence, gate_projected
from sea_torchrl.transforms.base import EnvTransform
from sea_torchrl.transforms.semantic_mapping import SemanticMapping


@dataclass
class FullMapperState:
    """Full-size buffers of one env's :class:`ConfidenceAwareFullMapper`, allocated once, mutated in place.

    Attributes:
        guess: (N, F, F) uint8, the completed class of every cell a local map covered (0 = none).
        confidence: (N, F, F) uint8, M_conf as levels: 0 = never covered, else ``1 + round(254 c)``
            (:func:`~sea_torchrl.mapping.confidence_fusion.quantize_confidence`).
        mask_conf: (N, M, M) bool, the local cells the last fusion stitched, per env.
        gated: (N, F, F) uint8, the paper's M_proj with the confidence gate
            (:func:`~sea_torchrl.mapping.confidence_fusion.gate_projected`); None without it.
    """

    guess: torch.Tensor
    confidence: torch.Tensor
    mask_conf: torch.Tensor
    gated: torch.Tensor | None = None

    def clear(self, envs: torch.Tensor | None) -> None:
        """Empty the maps of ``envs`` (all when None)."""
        gated = () if self.gated is None else (self.gated,)
        for grid in (self.guess, self.confidence, self.mask_conf, *gated):
            if envs is None:
                grid.zero_()
            else:
                grid.index_fill_(0, envs, 0)


class ConfidenceAwareFullMapper(EnvTransform):
    """Accumulates each period's local completed map into full maps, keeping the higher confidence per cell.

    Card:

    - in keys: ``m_cmplt`` (N, M, M) uint8 and ``m_conf`` (N, M, M) float32 in [0, 1] (from
      :class:`~sea_torchrl.transforms.map_completion.MapCompletion` and
      :class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation`), ``agent_cell`` and
      ``agent_local_cell`` (N, 2) int64 (their difference is the crop's corner on the full map); the full
      maps' size from the :class:`SemanticMapping` before it in the same env.
    - out keys: none. Its full-size maps stay in buffers (transitions carry kilobytes) and are published on
      the env's :class:`~sea_torchrl.transforms.full_maps.FullMaps` (``guess``, ``confidence_levels``),
      the one way metrics, rewards and pictures read them; ``completed_full_map`` and
      ``confidence_full_map`` (:mod:`~sea_torchrl.transforms.full_maps`) build M_cmplt and M_conf as
      floats on demand.
    - runs: once per outer step and at reset, after :class:`ConfidenceEstimation`.
    - state: :class:`FullMapperState`, the guess map and M_conf (N, F, F) uint8 and the last ``mask_conf``
      (with the gate also the gated M_proj, published as ``gated_labels``), one per base env, allocated at
      the first reset; a reset clears and re-fuses only the envs of ``"_reset"``.

    Each fusion (:func:`~sea_torchrl.mapping.confidence_fusion.fuse_confidence`) touches only the M x M
    windows: ``mask_conf = level(m_conf) > M_conf`` (strictly; a tie keeps the earlier label), M_conf takes
    the maximum, and ``guess = m_cmplt`` where ``mask_conf``. M_cmplt is the projected label wherever one is
    known and the guess elsewhere (:func:`~sea_torchrl.mapping.confidence_fusion.completed_map`), so it
    equals M_proj on every observed cell.

    With ``confidence_gate`` (SEA III.D read literally; the env's
    :class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation` must then keep the network's
    confidence on observed cells, ``trust_observed=False``): ``mask_conf`` also gates the paper's M_proj,
    kept here (:func:`~sea_torchrl.mapping.confidence_fusion.gate_projected`, in key ``m_proj``), and
    M_cmplt is built on it instead of on the per-step M_proj (``FullMaps.projected``).

    Args:
        confidence_gate: keep and publish the gated M_proj (module docstring of
            :mod:`~sea_torchrl.mapping.confidence_fusion`).
        min_confidence: the decoding rule (``completion.min_confidence``): a local cell whose confidence is
            below it is not stitched, so it stays unknown in M_cmplt unless a more confident earlier guess
            filled it; 0 stitches every cell.

    Examples:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from sea_torchrl.camera import Camera
        >>> from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet
        >>> from sea_torchrl.sim.env import IndoorExplorationEnv
        >>> from sea_torchrl.sim.scenes import load_split
        >>> from sea_torchrl.transforms.confidence_estimation import ConfidenceEstimation
        >>> from sea_torchrl.transforms.full_maps import completed_full_map, full_maps
        >>> from sea_torchrl.transforms.map_completion import MapCompletion
        >>> scenes = load_split("train", 1)
        >>> _ = torch.manual_seed(0)
        >>> env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=2), Compose(
        ...     SemanticMapping(Camera(), scenes[0].resolution, map_size=256, local_size=64),
        ...     MapCompletion(CompletionNet()), ConfidenceEstimation(ConfidenceNet()),
        ...     ConfidenceAwareFullMapper()))
        >>> td = env.reset()
        >>> maps = full_maps(env)
        >>> m_cmplt, known = completed_full_map(maps), maps.labels > 0
        >>> m_cmplt.shape, bool((m_cmplt[known] == maps.labels[known]).all())
        (torch.Size([2, 256, 256]), True)
    """

    def __init__(self, confidence_gate: bool = False, min_confidence: float = 0.0) -> None:
        gate_keys = ["m_proj"] if confidence_gate else []
        super().__init__(in_keys=["m_cmplt", "m_conf", "agent_cell", "agent_local_cell", *gate_keys])
        if isinstance(min_confidence, bool) or not (
            isinstance(min_confidence, (int, float)) and 0.0 <= min_confidence <= 1.0
        ):
            raise ValueError(f"min_confidence must be a number in [0, 1]; got {min_confidence!r}")
        self.confidence_gate = bool(confidence_gate)
        self.min_confidence = float(min_confidence)

    def _fuse(self, td: TensorDictBase, envs: torch.Tensor | None) -> None:
        """Fuse the local maps of ``envs`` (all when None) of ``td`` into their full maps."""
        s = self.state
        m_cmplt, m_conf = td.get("m_cmplt"), td.get("m_conf")
        corner = td.get("agent_cell") - td.get("agent_local_cell")
        if envs is not None:
            m_cmplt, m_conf, corner = m_cmplt[envs], m_conf[envs], corner[envs]
        mask = fuse_confidence(s.guess, s.confidence, m_cmplt, m_conf, corner, envs, self.min_confidence)
        if s.gated is not None:
            m_proj = td.get("m_proj")
            gate_projected(s.gated, m_proj if envs is None else m_proj[envs], mask, corner, envs)
        if envs is None:
            s.mask_conf.copy_(mask)
        else:
            s.mask_conf.index_copy_(0, envs, mask)

    # ---------------------------------------------------------------------------------------------- hooks
    def _allocate(self, tensordict_reset: TensorDictBase) -> FullMapperState:
        labels = self.find(SemanticMapping).maps.labels
        n, m = tensordict_reset.batch_size[0], tensordict_reset.get("m_cmplt").shape[-1]
        grid = (n, *labels.shape[1:])
        gated = torch.zeros(grid, dtype=torch.uint8, device=labels.device) if self.confidence_gate else None
        state = FullMapperState(
            guess=torch.zeros(grid, dtype=torch.uint8, device=labels.device),
            confidence=torch.zeros(grid, dtype=torch.uint8, device=labels.device),
            mask_conf=torch.zeros(n, m, m, dtype=torch.bool, device=labels.device),
            gated=gated,
        )
        self._publish(guess=state.guess, confidence_levels=state.confidence, gated_labels=state.gated)
        return state

    def _needs_new_state(self, state: FullMapperState, tensordict_reset: TensorDictBase) -> bool:
        full, local = self.maps.labels.shape[-1], tensordict_reset.get("m_cmplt").shape[-1]
        return state.guess.shape[-1] != full or state.mask_conf.shape[-1] != local

    def _clear(self, state: FullMapperState, envs: torch.Tensor | None) -> None:
        state.clear(envs)

    def _write_reset(
        self, state: FullMapperState, tensordict_reset: TensorDictBase, envs: torch.Tensor | None
    ) -> None:
        if envs is None or len(envs):
            self._fuse(tensordict_reset, envs)

    def _write_step(
        self, state: FullMapperState, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> None:
        self._fuse(next_tensordict, None)
