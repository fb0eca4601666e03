"""`ConfidenceAwareFullMapper`: the full confidence and completed maps M_conf, M_cmplt per env (SEA III.D)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

from sea_torchrl.mapping.confidence_fusion import completed_map, dequantize_confidence, fuse_confidence
from sea_torchrl.masks import reset_envs
from sea_torchrl.transforms.env_state import EnvState
from sea_torchrl.transforms.exploration_metrics import find_transform
from sea_torchrl.transforms.semantic_mapping import SemanticMapping


@dataclass
class FullMapperState:
    """Full-size buffers of one env's :class:`ConfidenceAwareFullMapper`, allocated once, mutated in place.

    Attributes:
        guess: (N, F, F) uint8, the completed class of every cell a local map covered (0 = none).
        confidence: (N, F, F) uint8, M_conf as levels: 0 = never covered, else ``1 + round(254 c)``
            (:func:`~sea_torchrl.mapping.confidence_fusion.quantize_confidence`).
        mask_conf: (N, M, M) bool, the local cells the last fusion stitched, per env.
    """

    guess: torch.Tensor
    confidence: torch.Tensor
    mask_conf: torch.Tensor

    def clear(self, envs: torch.Tensor) -> None:
        for grid in (self.guess, self.confidence, self.mask_conf):
            grid.index_fill_(0, envs, 0)


class ConfidenceAwareFullMapper(Transform):
    """Accumulates each period's local completed map into full maps, keeping the higher confidence per cell.

    Card:

    - in keys: ``m_cmplt`` (N, M, M) uint8 and ``m_conf`` (N, M, M) float32 in [0, 1] (from
      :class:`~sea_torchrl.transforms.map_completion.MapCompletion` and
      :class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation`), ``agent_cell`` and
      ``agent_local_cell`` (N, 2) int64 (their difference is the crop's corner on the full map); and the
      full labels M_proj of the :class:`SemanticMapping` of the same env.
    - out keys: none (full-size maps stay in buffers); :attr:`completed` is M_cmplt, :attr:`confidence` is
      M_conf, for metrics, rewards and pictures.
    - runs: once per outer step and at reset, after :class:`ConfidenceEstimation`.
    - state: :class:`FullMapperState`, the guess map and M_conf (N, F, F) uint8 and the last ``mask_conf``,
      one per base env, allocated at the first reset; a reset clears and re-fuses only the envs of
      ``"_reset"``.

    Each fusion (:func:`~sea_torchrl.mapping.confidence_fusion.fuse_confidence`) touches only the M x M
    windows: ``mask_conf = level(m_conf) > M_conf`` (strictly; a tie keeps the earlier label), M_conf takes
    the maximum, and ``guess = m_cmplt`` where ``mask_conf``. M_cmplt is the projected label wherever one is
    known and the guess elsewhere (:func:`~sea_torchrl.mapping.confidence_fusion.completed_map`), so it
    equals M_proj on every observed cell.

    Examples:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from sea_torchrl.camera import Camera
        >>> from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet
        >>> from sea_torchrl.sim.env import IndoorExplorationEnv
        >>> from sea_torchrl.sim.scenes import load_split
        >>> from sea_torchrl.transforms.confidence_estimation import ConfidenceEstimation
        >>> from sea_torchrl.transforms.map_completion import MapCompletion
        >>> scenes = load_split("train", 1)
        >>> _ = torch.manual_seed(0)
        >>> mapper = ConfidenceAwareFullMapper()
        >>> env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=2), Compose(
        ...     SemanticMapping(Camera(), scenes[0].resolution, map_size=256, local_size=64),
        ...     MapCompletion(CompletionNet()), ConfidenceEstimation(ConfidenceNet()), mapper))
        >>> td = env.reset()
        >>> labels = env.transform[0].state.labels
        >>> mapper.completed.shape, bool((mapper.completed[labels > 0] == labels[labels > 0]).all())
        (torch.Size([2, 256, 256]), True)
    """

    def __init__(self) -> None:
        super().__init__(in_keys=["m_cmplt", "m_conf", "agent_cell", "agent_local_cell"], out_keys=[])
        self._env_state = EnvState()

    @property
    def state(self) -> FullMapperState | None:
        """The buffers of the env this transform sits in (None before the first reset)."""
        return self._env_state.get(self)

    @property
    def completed(self) -> torch.Tensor | None:
        """(N, F, F) uint8 M_cmplt, a new tensor (one full map per env; chunk with
        :func:`~sea_torchrl.mapping.confidence_fusion.completed_map` for large batches)."""
        if self.state is None:
            return None
        return completed_map(self._mapping().state.labels, self.state.guess)

    @property
    def confidence(self) -> torch.Tensor | None:
        """(N, F, F) float32 M_conf in [0, 1] (0 where never covered), a new tensor."""
        return None if self.state is None else dequantize_confidence(self.state.confidence)

    def _mapping(self) -> SemanticMapping:
        mapping = find_transform(self.container, SemanticMapping)
        if mapping is None or mapping.state is None:
            raise RuntimeError(
                "ConfidenceAwareFullMapper needs a SemanticMapping before it in the same TransformedEnv"
            )
        return mapping

    def _fuse(self, td: TensorDictBase, envs: torch.Tensor | None) -> None:
        """Fuse the local maps of ``envs`` (all when None) of ``td`` into their full maps."""
        s = self.state
        m_cmplt, m_conf = td.get("m_cmplt"), td.get("m_conf")
        corner = td.get("agent_cell") - td.get("agent_local_cell")
        if envs is not None:
            m_cmplt, m_conf, corner = m_cmplt[envs], m_conf[envs], corner[envs]
        mask = fuse_confidence(s.guess, s.confidence, m_cmplt, m_conf, corner, envs)
        if envs is None:
            s.mask_conf.copy_(mask)
        else:
            s.mask_conf.index_copy_(0, envs, mask)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        mapping = self._mapping()
        m_cmplt = tensordict_reset.get("m_cmplt")
        n, m, f = m_cmplt.shape[0], m_cmplt.shape[-1], mapping.map_size
        device = mapping.state.labels.device
        if self.state is None or self.state.guess.shape != (n, f, f) or self.state.mask_conf.shape[-1] != m:
            grid = (n, f, f)
            self._env_state.set(
                self,
                FullMapperState(
                    guess=torch.zeros(grid, dtype=torch.uint8, device=device),
                    confidence=torch.zeros(grid, dtype=torch.uint8, device=device),
                    mask_conf=torch.zeros(n, m, m, dtype=torch.bool, device=device),
                ),
            )
            self._fuse(tensordict_reset, None)
            return tensordict_reset
        envs = reset_envs(tensordict, n, device)
        if len(envs):
            self.state.clear(envs)
            self._fuse(tensordict_reset, None if len(envs) == n else envs)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self._fuse(next_tensordict, None)
        return next_tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError(
            "ConfidenceAwareFullMapper keeps per-env state: use it inside a TransformedEnv, not on data"
        )
