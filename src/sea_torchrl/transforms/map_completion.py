"""`MapCompletion`: the local completed map m_cmplt of every env, once per goal period (SEA III.B)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Bounded, Composite

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.models.completion_ops import complete
from sea_torchrl.transforms.local_network import LocalMapNetwork, prepare_net


@dataclass
class CompletionState:
    """Buffers of one env's :class:`MapCompletion`, allocated at the first reset and mutated in place.

    Attributes:
        m_pred: (N, C, M, M) float32, the last logits of the completion network (C = 41 classes); None for
            a net that shares its trunk with its confidence head (it never makes full-size logits).
        m_cmplt: (N, M, M) uint8, the last completed local maps.
        conf_logits: (N, M, M) float32, the confidence logits of a shared-trunk net's same pass; else None.
    """

    m_pred: torch.Tensor | None = None
    m_cmplt: torch.Tensor | None = None
    conf_logits: torch.Tensor | None = None


class MapCompletion(LocalMapNetwork):
    """Fills the unseen cells of each env's local projected map with the completion network's prediction.

    Card:

    - in keys: ``m_proj`` (N, M, M) uint8, the local crop of M_proj (0 = unknown).
    - out keys: ``m_cmplt`` (N, M, M) uint8, ``m_proj`` with its unseen cells set to ``argmax m_pred``
      (:func:`~sea_torchrl.models.completion_ops.complete`): observed cells keep their class.
    - runs: once per outer step and at reset. Place it after ``ClosedLoopMultiAction``, so that it runs once
      per goal period on the period's last observation, not at every low-level step.
    - state: :class:`CompletionState`, the last ``m_pred`` (N, 41, M, M) float32 logits and ``m_cmplt``,
      one per base env (:class:`~sea_torchrl.transforms.base.EnvTransform`), allocated at the first
      reset; a partial reset recomputes only the envs of ``"_reset"``.
    - without an env (``forward`` on a tensordict, e.g. in a replay buffer): ``m_cmplt`` of its ``m_proj``
      (any batch shape), no state kept.

    ``m_pred`` is not an output key: at 41 x 128 x 128 float32 it is 2.7 MB per env, and transitions carry
    kilobytes (DESIGN). :class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation` reads it
    from this transform's state (:attr:`m_pred`) in the same env.

    The network runs batched under ``torch.inference_mode`` on the env's device (it is moved there at reset)
    and always in eval mode, whatever ``train()`` says; the transform turns its ``requires_grad`` off.

    A net with ``shares_trunk`` and ``infer`` (:class:`~sea_torchrl.models.completion_v2.CompletionNetV2`)
    runs once for both outputs: ``infer(m_proj)`` gives the class map and the confidence logits, which the
    state keeps as ``conf_logits`` for the :class:`ConfidenceEstimation` after it; ``m_pred`` stays None.

    Args:
        net: ``net(m_proj (N, M, M) uint8) -> (N, C, M, M)`` float logits, e.g.
            :class:`~sea_torchrl.models.resnet_fcn.CompletionNet` (M a multiple of 32 for it), or a
            :class:`~sea_torchrl.models.completion_v2.CompletionNetV2` (M a multiple of 8).

    Examples:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from sea_torchrl.camera import Camera
        >>> from sea_torchrl.models.resnet_fcn import CompletionNet
        >>> from sea_torchrl.sim.env import IndoorExplorationEnv
        >>> from sea_torchrl.sim.scenes import load_split
        >>> from sea_torchrl.transforms.semantic_mapping import SemanticMapping
        >>> scenes = load_split("train", 1)
        >>> _ = torch.manual_seed(0)
        >>> env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=2), Compose(
        ...     SemanticMapping(Camera(), scenes[0].resolution, map_size=256, local_size=64),
        ...     MapCompletion(CompletionNet())))
        >>> td = env.reset()
        >>> observed = td["m_proj"] > 0
        >>> td["m_cmplt"].shape, bool((td["m_cmplt"][observed] == td["m_proj"][observed]).all())
        (torch.Size([2, 64, 64]), True)
    """

    def __init__(self, net: nn.Module) -> None:
        super().__init__(net, "m_cmplt", "m_proj to logits")

    @property
    def m_pred(self) -> torch.Tensor | None:
        """(N, C, M, M) float32, the last period's logits (None before the first reset); do not modify."""
        return None if self.state is None else self.state.m_pred

    def _new_state(self) -> CompletionState:
        return CompletionState()

    @property
    def conf_logits(self) -> torch.Tensor | None:
        """(N, M, M) float32 confidence logits of a shared-trunk net's last pass, else None; do not modify."""
        return None if self.state is None else self.state.conf_logits

    def _infer(self, m_proj: torch.Tensor, envs: torch.Tensor | None) -> dict[str, torch.Tensor]:
        if getattr(self.net, "shares_trunk", False):
            labels, conf = self.net.infer(m_proj)
            return {"m_cmplt": torch.where(m_proj == 0, labels, m_proj), "conf_logits": conf}
        m_pred = self.net(m_proj)
        return {"m_pred": m_pred.float(), "m_cmplt": complete(m_proj, m_pred)}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``m_cmplt`` of the tensordict's ``m_proj`` (..., M, M) uint8, without state (no env needed)."""
        m_proj = tensordict.get("m_proj")
        flat = m_proj.reshape(-1, *m_proj.shape[-2:])
        prepare_net(self.net, flat.device)
        with torch.inference_mode():
            if getattr(self.net, "shares_trunk", False):
                m_cmplt = torch.where(flat == 0, self.net.infer(flat)[0], flat)
            else:
                m_cmplt = complete(flat, self.net(flat))
        return tensordict.set("m_cmplt", m_cmplt.clone().reshape(m_proj.shape))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        proj = observation_spec["m_proj"]
        observation_spec["m_cmplt"] = Bounded(
            0, NUM_CLASSES - 1, shape=proj.shape, dtype=torch.uint8, device=proj.device
        )
        return observation_spec
