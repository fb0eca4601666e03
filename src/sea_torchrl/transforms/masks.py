"""Reading TorchRL's ``"_reset"`` mask the same way in every stateful transform."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase


def reset_envs(tensordict: TensorDictBase | None, n: int, device: torch.device) -> torch.Tensor:
    """Indices of the envs to reset: those of ``tensordict["_reset"]``, or all ``n`` when there is no mask.

    Examples:
        >>> from tensordict import TensorDict
        >>> reset_envs(TensorDict({"_reset": torch.tensor([[True], [False], [True]])}, [3]), 3, "cpu")
        tensor([0, 2])
        >>> reset_envs(None, 2, "cpu")
        tensor([0, 1])
    """
    mask = None if tensordict is None else tensordict.get("_reset", None)
    if mask is None:
        return torch.arange(n, device=device)
    return torch.nonzero(mask.reshape(n)).flatten().to(device)
