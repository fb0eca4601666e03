"""`LocalMapNetwork`: the shell shared by the transforms that run a network on each env's local map once per
goal period (:class:`~sea_torchrl.transforms.map_completion.MapCompletion`,
:class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn

from sea_torchrl.transforms.base import EnvTransform


def prepare_net(net: nn.Module, device: torch.device) -> None:
    """Put an inference network on ``device`` in eval mode without gradients (in place; once per reset)."""
    net.eval().requires_grad_(False)
    param = next(iter(net.parameters()), None)
    if param is not None and param.device != device:
        net.to(device)


class LocalMapNetwork(EnvTransform, ABC):
    """Reads ``m_proj``, runs ``net`` on the envs that need it, writes one (N, M, M) output key.

    Subclasses define ``_new_state()`` (a state dataclass whose buffers are None until the first run) and
    ``_infer(m_proj, envs)`` (the new values of those buffers for ``envs``, all when None). This shell
    stores them (the first run makes the buffers), moves the network to the env's device at reset, keeps it
    in eval mode whatever ``train()`` says, runs it under ``torch.inference_mode``, recomputes only the envs
    of ``"_reset"`` on a partial reset, and writes a clone of the buffer named like the out key.
    """

    def __init__(self, net: nn.Module, out_key: str, expects: str) -> None:
        if not isinstance(net, nn.Module):
            raise TypeError(f"net must be an nn.Module mapping {expects}; got {type(net).__name__}")
        super().__init__(in_keys=["m_proj"], out_keys=[out_key])
        self.net = net

    def train(self, mode: bool = True) -> LocalMapNetwork:
        super().train(mode)
        self.net.eval()  # an inference transform: batch norm never sees env data in training mode
        return self

    @abstractmethod
    def _new_state(self) -> Any:
        """A state whose buffers are all None (made at the first run)."""

    @abstractmethod
    def _infer(self, m_proj: torch.Tensor, envs: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """Buffer name -> new (len(m_proj), ...) values, from the ``m_proj`` of ``envs`` (all when None)."""

    def _output(self, state: Any) -> torch.Tensor:
        return getattr(state, self.out_keys[0])

    def _update(self, state: Any, m_proj: torch.Tensor, envs: torch.Tensor | None) -> None:
        with torch.inference_mode():
            values = self._infer(m_proj if envs is None else m_proj[envs], envs)
            for name, value in values.items():
                buffer = getattr(state, name)
                if buffer is None:  # the first run, of every env
                    setattr(state, name, value.clone())
                elif envs is None:
                    buffer.copy_(value)
                else:
                    buffer.index_copy_(0, envs, value.to(buffer.dtype))

    # ---------------------------------------------------------------------------------------------- hooks
    def _allocate(self, tensordict_reset: TensorDictBase) -> Any:
        return self._new_state()

    def _needs_new_state(self, state: Any, tensordict_reset: TensorDictBase) -> bool:
        return self._output(state).shape != tensordict_reset.get("m_proj").shape

    def _write_reset(self, state: Any, tensordict_reset: TensorDictBase, envs: torch.Tensor | None) -> None:
        m_proj = tensordict_reset.get("m_proj")
        prepare_net(self.net, m_proj.device)
        if envs is None or len(envs):
            self._update(state, m_proj, envs)
        tensordict_reset.set(self.out_keys[0], self._output(state).clone())

    def _write_step(self, state: Any, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> None:
        self._update(state, next_tensordict.get("m_proj"), None)
        next_tensordict.set(self.out_keys[0], self._output(state).clone())
