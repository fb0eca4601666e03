"""The torch ops and the CPU kernel of every stage in ``sea_torchrl.twins.TWINS`` agree bit for bit."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from sea_torchrl.twins import TWINS
from tests.twin_cases import CASES

SEEDS = (0, 1, 2)


def flatten(value, prefix: str = "out"):
    """(path, tensor or scalar) leaves of nested tuples, lists, dicts, dataclasses and named tuples."""
    if isinstance(value, torch.Tensor):
        yield prefix, value
    elif isinstance(value, np.ndarray):
        yield prefix, torch.from_numpy(value)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            yield from flatten(getattr(value, f.name), f"{prefix}.{f.name}")
    elif isinstance(value, tuple | list):
        for i, v in enumerate(value):
            yield from flatten(v, f"{prefix}[{i}]")
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from flatten(v, f"{prefix}[{k!r}]")
    else:
        yield prefix, value


def assert_identical(a, b) -> None:
    left, right = list(flatten(a)), list(flatten(b))
    assert [p for p, _ in left] == [p for p, _ in right]
    for (path, x), (_, y) in zip(left, right, strict=True):
        if isinstance(x, torch.Tensor):
            assert x.dtype == y.dtype and x.shape == y.shape, path
            assert torch.equal(x, y) or (x.is_floating_point() and torch.equal(x.isnan(), y.isnan())
                                         and torch.equal(x.nan_to_num(), y.nan_to_num())), path
        else:
            assert x == y, path


def test_every_twin_has_inputs():
    assert sorted(CASES) == sorted(t.name for t in TWINS)


@pytest.mark.parametrize("twin", TWINS, ids=lambda t: t.name)
@pytest.mark.parametrize("seed", SEEDS)
def test_twin_bit_identical(twin, seed):
    args, kwargs, outputs = CASES[twin.name](seed)
    results = []
    for body in (twin.torch_impl, twin.kernel_impl):
        a, k = copy.deepcopy(args), copy.deepcopy(kwargs)
        results.append(outputs(body(*a, **k), a, k))
    assert_identical(*results)
