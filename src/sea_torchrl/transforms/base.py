"""`EnvTransform`: the base of every transform that keeps per-env state of an env's episodes.

A stateful transform declares its keys and specs and fills four hooks; the base owns the rest: the state
(one per base env), the reset skeleton, the flattening of batched envs, the lookup of another transform of
the same env, the handle on the full maps, and the one refusal outside an env. The template, a transform
that counts the steps of each env's episode:

    >>> from dataclasses import dataclass
    >>> import torch
    >>> from torchrl.data import Unbounded
    >>> @dataclass
    ... class Count:
    ...     steps: torch.Tensor  # (N,) int64, steps since each env's last reset
    >>> class StepsSinceReset(EnvTransform):
    ...     def __init__(self):
    ...         super().__init__(in_keys=[], out_keys=["steps"])    # reads no key, writes "steps"
    ...     def _allocate(self, td):                                # td: (N,), at the first reset
    ...         return Count(torch.zeros(td.batch_size[0], dtype=torch.int64, device=td.device))
    ...     def _clear(self, state, envs):                          # envs: the reset envs, None = all
    ...         state.steps[selected(envs)] = 0
    ...     def _write_reset(self, state, td, envs):                # every out key, at reset too
    ...         td.set("steps", state.steps[:, None].clone())
    ...     def _write_step(self, state, td, next_td):
    ...         state.steps += 1
    ...         next_td.set("steps", state.steps[:, None].clone())
    ...     def transform_observation_spec(self, spec):
    ...         spec["steps"] = Unbounded(shape=(*spec.shape, 1), dtype=torch.int64, device=spec.device)
    ...         return spec
    >>> from torchrl.envs import TransformedEnv
    >>> from sea_torchrl.sim.env import IndoorExplorationEnv
    >>> from sea_torchrl.sim.scenes import load_split
    >>> env = TransformedEnv(IndoorExplorationEnv(load_split("train", 1), num_envs=2), StepsSinceReset())
    >>> env.rollout(3)["next", "steps"][:, :, 0].tolist()
    [[1, 2, 3], [1, 2, 3]]
    >>> td = env.reset(env.rand_step(env.reset())["next"].set("_reset", torch.tensor([[True], [False]])))
    >>> td["steps"][:, 0].tolist()
    [0, 1]
    >>> lone = StepsSinceReset()
    >>> lone.state is None
    True
    >>> lone(td)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    RuntimeError: StepsSinceReset keeps per-env state of an env's episodes: use it inside a TransformedEnv ...
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, EnvBase, Transform, TransformedEnv

from sea_torchrl.masks import reset_envs
from sea_torchrl.transforms._env_keyed import EnvKeyed
from sea_torchrl.transforms.full_maps import FullMaps, full_maps, publish

T = TypeVar("T", bound=Transform)


def selected(envs: torch.Tensor | None) -> torch.Tensor | slice:
    """The rows of ``envs`` for indexing a (N, ...) buffer: the index itself, or every row when None."""
    return slice(None) if envs is None else envs


@dataclass
class _Slot:
    """One base env's state of one transform, with the env count it was allocated for."""

    num_envs: int
    state: Any


class EnvTransform(Transform):
    """A TorchRL transform that keeps per-env state of an env's episodes (maps, running metrics, previous
    values), one state per base env.

    Card of what the base does for a subclass:

    - state: :attr:`state`, what :meth:`_allocate` returned, kept per *base env*: TorchRL's clones of the
      transform inside one env (for specs, and at every inner step of ``ClosedLoopMultiAction``) share it, a
      clone in another env (``transform.clone()``) has its own; None before the first reset, also on a
      transform never attached to an env.
    - reset (``_reset``, called by TorchRL at every reset; it never calls ``_call`` at reset): at the first
      reset, when the env count changes or when :meth:`_needs_new_state` says so, a new state is allocated
      and every env counts as reset (``envs = None``); otherwise ``envs`` are the envs of ``"_reset"`` (all
      when there is no mask), whose buffers :meth:`_clear` empties; an all-False ``"_reset"`` leaves the
      state as it is. Then :meth:`_write_reset` starts the episodes of ``envs`` and writes the reset
      observation: every out key, for every env (collectors stack reset and step outputs).
    - step (``_step``): :meth:`_write_step` updates the state from the step and writes the out keys.
    - batch shapes: inside a ``TransformedEnv`` over a ``SerialEnv`` / ``ParallelEnv`` of a batched env
      (batch ``[K, n]``), the hooks see one flat env axis ``N = K * n`` (``(N, ...)`` tensordicts); the out
      keys they write are viewed back to ``[K, n, ...]``.
    - another transform of the env: :meth:`find`; the full-size maps of the env: :attr:`maps`
      (:class:`~sea_torchrl.transforms.full_maps.FullMaps`), published by their owners with
      :meth:`_publish`.
    - without an env (``forward`` / ``_call`` on a tensordict, in ``nn.Sequential``, in a replay buffer):
      one ``RuntimeError`` line saying why. A transform that can work on data overrides ``forward``.

    Hooks (tensordicts flat, ``(N, ...)``; ``envs`` None = all, else an int64 index tensor):

    - ``_allocate(td_reset) -> state``: new, cleared buffers for ``td_reset.batch_size[0]`` envs.
    - ``_clear(state, envs)``: empty the buffers of ``envs`` (default: nothing to empty).
    - ``_write_reset(state, td_reset, envs)``: start the episodes of ``envs`` from the reset observation
      (``envs`` may be empty: an all-False mask, nothing to start) and write the out keys into ``td_reset``.
    - ``_write_step(state, td, next_td)``: update the state from one step and write the out keys into
      ``next_td``.
    - ``_needs_new_state(state, td_reset)``: True when the state cannot serve ``td_reset`` for a reason
      other than the env count (e.g. a local map size changed).

    Args:
        in_keys: the tensordict keys it reads.
        out_keys: the keys it writes (each with a spec from ``transform_*_spec``).
    """

    def __init__(self, in_keys: list[str] | None = None, out_keys: list[str] | None = None) -> None:
        super().__init__(in_keys=in_keys, out_keys=out_keys)
        self._states = EnvKeyed()

    # ------------------------------------------------------------------------------------- state, lookups
    def _base_env(self) -> EnvBase | None:
        """The innermost env under this transform's container; None when it sits in no env."""
        try:
            env = self.container
        except (AttributeError, ValueError):  # never attached, or in a Compose that is in no env
            return None
        while isinstance(env, TransformedEnv):
            env = env.base_env
        return env

    @property
    def state(self) -> Any:
        """The state of the env this transform sits in; None before its first reset or outside an env."""
        slot = self._states.get(self._base_env())
        return None if slot is None else slot.state

    @property
    def maps(self) -> FullMaps | None:
        """The read-only handle on the full-size maps of this transform's env (None before they exist)."""
        env = self._base_env()
        return None if env is None else full_maps(env)

    def _publish(self, **fields: Any) -> None:
        """Publish views of this transform's full-size buffers as fields of the env's :attr:`maps`."""
        publish(self._require_env(), **fields)

    def find(self, cls: type[T]) -> T:
        """The first ``cls`` transform before this one in the same TransformedEnv.

        Raises:
            RuntimeError: there is none (or this transform is in no env).
        """
        for transform in self._transforms_before():
            if isinstance(transform, cls):
                return transform
        raise RuntimeError(
            f"{type(self).__name__} needs a {cls.__name__} before it in the same TransformedEnv"
        )

    def _transforms_before(self) -> Iterator[Transform]:
        """The transforms that run before this one in its env, in order (nested Composes flattened)."""
        try:
            env = self.container
        except (AttributeError, ValueError):
            env = None
        if env is None:
            raise self._refusal()
        for transform in _transforms_of(env):
            if transform is self:
                return
            yield transform

    def _require_env(self) -> EnvBase:
        env = self._base_env()
        if env is None:
            raise self._refusal()
        return env

    def _refusal(self) -> RuntimeError:
        return RuntimeError(
            f"{type(self).__name__} keeps per-env state of an env's episodes: use it inside a TransformedEnv "
            "(env.append_transform(...))"
        )

    # ------------------------------------------------------------------------------------------- hooks
    def _allocate(self, tensordict_reset: TensorDictBase) -> Any:
        raise NotImplementedError

    def _clear(self, state: Any, envs: torch.Tensor | None) -> None:
        """Empty the buffers of ``envs`` (None = all); the default keeps nothing to empty."""

    def _write_reset(self, state: Any, tensordict_reset: TensorDictBase, envs: torch.Tensor | None) -> None:
        raise NotImplementedError

    def _write_step(self, state: Any, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> None:
        raise NotImplementedError

    def _needs_new_state(self, state: Any, tensordict_reset: TensorDictBase) -> bool:
        """Whether ``state`` cannot serve ``tensordict_reset`` for a reason other than the env count."""
        return False

    # ---------------------------------------------------------------------------------------- TorchRL
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        env = self._require_env()
        missing = [key for key in self.in_keys if key not in tensordict_reset.keys(True)]
        if missing:
            raise RuntimeError(
                f"{type(self).__name__} needs {missing[0]!r} from a transform before it in the same "
                "TransformedEnv (or from the base env)"
            )
        flat = _flat(tensordict_reset)
        n = flat.batch_size[0]
        slot = self._states.get(env)
        if slot is None or slot.num_envs != n or self._needs_new_state(slot.state, flat):
            slot = _Slot(n, self._allocate(flat))
            self._states.set(env, slot)
            envs = None  # a new state is clear: every env starts an episode
        else:
            envs = reset_envs(tensordict, n, _device_of(flat))
            if len(envs) == n:
                envs = None
            if envs is None or len(envs):
                self._clear(slot.state, envs)
        self._write_reset(slot.state, flat, envs)
        return _view_back(tensordict_reset, flat, self.out_keys)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        state = self.state
        if state is None:
            raise RuntimeError(f"{type(self).__name__} was stepped before its env's first reset")
        flat_next = _flat(next_tensordict)
        self._write_step(state, _flat(tensordict), flat_next)
        return _view_back(next_tensordict, flat_next, self.out_keys)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        raise self._refusal()

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise self._refusal()


def find_transform(env: EnvBase, cls: type[T]) -> T | None:
    """The first ``cls`` transform of ``env`` (a TransformedEnv; nested Composes and envs searched), or None.

    Examples:
        >>> from torchrl.envs import Compose, InitTracker, StepCounter, TransformedEnv
        >>> from torchrl.envs.custom import PendulumEnv
        >>> env = TransformedEnv(PendulumEnv(), Compose(InitTracker(), StepCounter()))
        >>> find_transform(env, StepCounter) is env.transform[1], find_transform(env, EnvTransform)
        (True, None)
    """
    return next((t for t in _transforms_of(env) if isinstance(t, cls)), None)


def _transforms_of(env: EnvBase) -> Iterator[Transform]:
    """Every transform of ``env`` in the order they run: the innermost TransformedEnv's first."""
    roots = []
    while isinstance(env, TransformedEnv):
        roots.append(env.transform)
        env = env.base_env
    for root in reversed(roots):
        yield from _flatten(root)


def _flatten(transform: Transform) -> Iterator[Transform]:
    if isinstance(transform, Compose):
        for t in transform.transforms:
            yield from _flatten(t)
    else:
        yield transform


def _flat(tensordict: TensorDictBase) -> TensorDictBase:
    """``tensordict`` with its batch dims flattened to one env axis (itself when it has one already)."""
    return tensordict if tensordict.batch_dims == 1 else tensordict.reshape(-1)


def _view_back(tensordict: TensorDictBase, flat: TensorDictBase, keys: list) -> TensorDictBase:
    """Set the ``keys`` written into ``flat`` on ``tensordict``, viewed to its batch shape."""
    if flat is not tensordict:
        for key in keys:
            value = flat.get(key, None)
            if value is not None:
                tensordict.set(key, value.reshape(*tensordict.batch_size, *value.shape[1:]))
    return tensordict


def _device_of(tensordict: TensorDictBase) -> torch.device:
    if tensordict.device is not None:
        return tensordict.device
    leaf = next(iter(tensordict.values(True, True)), None)
    return torch.device("cpu") if leaf is None else leaf.device
