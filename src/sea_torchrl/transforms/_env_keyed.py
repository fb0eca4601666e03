"""`EnvKeyed`: values held per env object, weakly, so that a closed or dropped env takes its buffers along."""

from __future__ import annotations

import weakref
from typing import Any

from torchrl.envs import EnvBase


class EnvKeyed:
    """Values keyed weakly by env object; pickles and copies as empty (they belong to live envs only).

    Shallow copies of the object that holds it (TorchRL's ``Transform.clone``) share it, so every clone
    finds the value of its own env.

    Examples:
        >>> import copy
        >>> store = EnvKeyed()
        >>> store.get(None) is None, copy.deepcopy(store).get(None) is None
        (True, True)
    """

    def __init__(self) -> None:
        self._by_env: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def get(self, env: EnvBase | None) -> Any:
        """The value of ``env``, or None (also when ``env`` is None)."""
        return None if env is None else self._by_env.get(env)

    def set(self, env: EnvBase, value: Any) -> None:
        self._by_env[env] = value

    def __reduce__(self):
        # A pickled or deep-copied transform starts without state: its buffers belong to this process's envs.
        return (EnvKeyed, ())
