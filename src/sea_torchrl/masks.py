"""Reading TorchRL's ``"_reset"`` / ``"_step"`` masks the same way in the env and every stateful transform."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase


def masked_envs(
    tensordict: TensorDictBase | None, key: str, n: int, device: torch.device | str
) -> torch.Tensor | None:
    """Indices of the envs a ``(N,)`` or ``(N, 1)`` bool mask under ``key`` selects; None when there is none.

    Examples:
        >>> from tensordict import TensorDict
        >>> masked_envs(TensorDict({"_step": torch.tensor([False, True])}, [2]), "_step", 2, "cpu")
        tensor([1])
    """
    mask = None if tensordict is None else tensordict.get(key, None)
    return None if mask is None else torch.nonzero(mask.reshape(n)).flatten().to(device)


def reset_envs(tensordict: TensorDictBase | None, n: int, device: torch.device | str) -> torch.Tensor:
    """Indices of the envs to reset: those of ``tensordict["_reset"]``, or all ``n`` when there is no mask.

    Examples:
        >>> from tensordict import TensorDict
        >>> reset_envs(TensorDict({"_reset": torch.tensor([[True], [False], [True]])}, [3]), 3, "cpu")
        tensor([0, 2])
        >>> reset_envs(None, 2, "cpu")
        tensor([0, 1])
    """
    envs = masked_envs(tensordict, "_reset", n, device)
    return torch.arange(n, device=device) if envs is None else envs
