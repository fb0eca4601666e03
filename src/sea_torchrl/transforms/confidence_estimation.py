"""`ConfidenceEstimation`: the local confidence map m_conf of every env, once per goal period (SEA III.B)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torchrl.data import Bounded, Composite

from sea_torchrl.transforms.local_network import LocalMapNetwork
from sea_torchrl.transforms.map_completion import MapCompletion


@dataclass
class ConfidenceState:
    """Buffers of one env's :class:`ConfidenceEstimation`.

    Attributes:
        m_conf: (N, M, M) float32 in [0, 1], the last local confidence maps.
    """

    m_conf: torch.Tensor | None = None


class ConfidenceEstimation(LocalMapNetwork):
    """How likely each cell of the local completed map is right: ``sigmoid(net(m_pred, m_proj))``.

    Card:

    - in keys: ``m_proj`` (N, M, M) uint8; and ``m_pred`` (N, 41, M, M) float32 logits, read from the state
      of the :class:`~sea_torchrl.transforms.map_completion.MapCompletion` before it in the same env (not
      from the tensordict: transitions carry kilobytes, m_pred is 2.7 MB per env).
    - out keys: ``m_conf`` (N, M, M) float32 in [0, 1]; observed cells (``m_proj > 0``) are 1: their class
      is what the agent saw, and the full mapper must never let a guess overwrite them (unless
      ``trust_observed=False``).
    - runs: once per outer step and at reset, after :class:`MapCompletion` (after ``ClosedLoopMultiAction``).
    - state: :class:`ConfidenceState`, the last ``m_conf``, one per base env, allocated at the first reset;
      a partial reset recomputes only the envs of ``"_reset"``.

    The network runs batched under ``torch.inference_mode`` on the env's device (moved there at reset),
    always in eval mode and without ``requires_grad``.

    With a :class:`~sea_torchrl.models.completion_v2.TrunkConfidence` (one trunk for both nets) it reads
    the confidence logits the :class:`MapCompletion` computed in its pass (``conf_logits``) instead.

    Args:
        net: ``net(m_pred (N, C, M, M) float, m_proj (N, M, M) uint8) -> (N, M, M)`` float logits, e.g.
            :class:`~sea_torchrl.models.resnet_fcn.ConfidenceNet`, or the ``TrunkConfidence`` of the env's
            completion net.
        trust_observed: observed cells get confidence 1 (the default); False keeps the network's confidence
            on every cell, as SEA III.D reads literally (``mapping.confidence_gate``, where ``mask_conf``
            then gates observed cells too).

    Examples:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from sea_torchrl.camera import Camera
        >>> from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet
        >>> from sea_torchrl.sim.env import IndoorExplorationEnv
        >>> from sea_torchrl.sim.scenes import load_split
        >>> from sea_torchrl.transforms.semantic_mapping import SemanticMapping
        >>> scenes = load_split("train", 1)
        >>> _ = torch.manual_seed(0)
        >>> env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=2), Compose(
        ...     SemanticMapping(Camera(), scenes[0].resolution, map_size=256, local_size=64),
        ...     MapCompletion(CompletionNet()), ConfidenceEstimation(ConfidenceNet())))
        >>> td = env.reset()
        >>> bool((td["m_conf"][td["m_proj"] > 0] == 1).all()), "m_pred" in td.keys()
        (True, False)
    """

    def __init__(self, net: nn.Module, trust_observed: bool = True) -> None:
        super().__init__(net, "m_conf", "(m_pred, m_proj) to logits")
        self.trust_observed = bool(trust_observed)

    def _new_state(self) -> ConfidenceState:
        return ConfidenceState()

    def _infer(self, m_proj: torch.Tensor, envs: torch.Tensor | None) -> dict[str, torch.Tensor]:
        completion = self.find(MapCompletion)
        if getattr(self.net, "shares_trunk", False):
            # The head ran in the completion's pass (one trunk): read its logits, do not run it twice.
            if completion.net is not self.net.completion:
                raise ValueError(
                    "this TrunkConfidence belongs to another completion net than the env's MapCompletion"
                )
            logits = completion.conf_logits
        else:
            logits = completion.m_pred
            logits = self.net(logits if envs is None else logits[envs], m_proj)
            envs = None
        if envs is not None:
            logits = logits[envs]
        m_conf = torch.sigmoid(logits.float())
        return {"m_conf": torch.where(m_proj > 0, 1.0, m_conf) if self.trust_observed else m_conf}

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        proj = observation_spec["m_proj"]
        observation_spec["m_conf"] = Bounded(
            0.0, 1.0, shape=proj.shape, dtype=torch.float32, device=proj.device
        )
        return observation_spec
