"""`LocalMapNetwork`: the shell shared by the transforms that run a network on each env's local map once per
goal period (:class:`~sea_torchrl.transforms.map_completion.MapCompletion`,
:class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation`)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import Transform

from sea_torchrl.masks import reset_envs
from sea_torchrl.transforms.env_state import EnvState


def prepare_net(net: nn.Module, device: torch.device) -> None:
    """Put an inference network on ``device`` in eval mode without gradients (in place; once per reset)."""
    net.eval().requires_grad_(False)
    param = next(iter(net.parameters()), None)
    if param is not None and param.device != device:
        net.to(device)


class LocalMapNetwork(Transform, ABC):
    """Reads ``m_proj``, runs ``net`` on the envs that need it, writes one (N, M, M) output key.

    Subclasses define ``_run(m_proj, envs, allocate)`` (compute for ``envs``, all when None, into the
    per-env state; ``allocate`` makes the buffers first) and ``_output()`` (the state tensor written under
    ``out_key``). This shell keeps the state per base env (:class:`EnvState`), moves the network to the
    env's device at reset, keeps it in eval mode whatever ``train()`` says, recomputes only the envs of
    ``"_reset"`` on a partial reset, and hands out clones.
    """

    def __init__(self, net: nn.Module, out_key: str, expects: str) -> None:
        if not isinstance(net, nn.Module):
            raise TypeError(f"net must be an nn.Module mapping {expects}; got {type(net).__name__}")
        super().__init__(in_keys=["m_proj"], out_keys=[out_key])
        self.net = net
        self._env_state = EnvState()

    @property
    def state(self):
        """The buffers of the env this transform sits in (None before the first reset)."""
        return self._env_state.get(self)

    def train(self, mode: bool = True) -> LocalMapNetwork:
        super().train(mode)
        self.net.eval()  # an inference transform: batch norm never sees env data in training mode
        return self

    @abstractmethod
    def _run(self, m_proj: torch.Tensor, envs: torch.Tensor | None, allocate: bool = False) -> None:
        """Compute the output of ``envs`` (all when None) from their ``m_proj`` into the state."""

    @abstractmethod
    def _output(self) -> torch.Tensor:
        """The (N, M, M) state tensor written under the out key."""

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        m_proj = tensordict_reset.get("m_proj")
        n, device = m_proj.shape[0], m_proj.device
        prepare_net(self.net, device)
        if self.state is None or self._output().shape != m_proj.shape:
            self._run(m_proj, None, allocate=True)
        else:
            envs = reset_envs(tensordict, n, device)
            if len(envs) == n:
                self._run(m_proj, None)
            elif len(envs):
                self._run(m_proj[envs], envs)
        tensordict_reset.set(self.out_keys[0], self._output().clone())
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self._run(next_tensordict.get("m_proj"), None)
        next_tensordict.set(self.out_keys[0], self._output().clone())
        return next_tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError(
            f"{type(self).__name__} keeps per-env state: use it inside a TransformedEnv, not on data"
        )
