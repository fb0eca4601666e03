"""Where stateful transforms keep their per-env buffers.

TorchRL rebuilds a transform's *parent* env from shallow clones of the transforms before it (for specs, and
at every inner step of ``ClosedLoopMultiAction``), so those clones must see the same buffers; a transform
cloned into *another* env must not. Keying the state by the base env does both: clones share this object,
and each base env finds its own entry.
"""

from __future__ import annotations

import weakref
from typing import Any

from torchrl.envs import EnvBase, Transform, TransformedEnv


def base_env_of(transform: Transform) -> EnvBase | None:
    """The base env under the transform's container, or None when it is not in an env."""
    try:
        container = transform.container
    except AttributeError:  # never attached
        return None
    if isinstance(container, TransformedEnv):
        return container.base_env
    return container


class EnvState:
    """Per-base-env state of one transform (and of its shallow clones).

    Examples:
        >>> from torchrl.envs import Transform
        >>> EnvState().get(Transform()) is None
        True
    """

    def __init__(self) -> None:
        self._by_env: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def get(self, transform: Transform) -> Any:
        env = base_env_of(transform)
        return None if env is None else self._by_env.get(env)

    def set(self, transform: Transform, value: Any) -> None:
        env = base_env_of(transform)
        if env is None:
            raise RuntimeError(
                f"{type(transform).__name__} keeps per-env state: use it inside a TransformedEnv"
            )
        self._by_env[env] = value
