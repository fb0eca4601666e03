"""Inputs for the bit-identity walk of :data:`sea_torchrl.twins.TWINS` (``tests/test_twins.py``).

``CASES[name](seed)`` returns ``(args, kwargs, outputs)`` for the twin called ``name``: a small random input
drawn from ``seed``, and ``outputs(result, args, kwargs)``, what to compare after the call (the return
value, and for in-place stages the arguments they mutate). Each twin's body is called on its own deep copy
of the input, so in-place stages see identical starting buffers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def returned(result: Any, args: tuple, kwargs: dict) -> Any:
    """Compare the return value only (the default for pure stages)."""
    return result


Case = Callable[[int], tuple[tuple, dict, Callable[[Any, tuple, dict], Any]]]

#: twin name -> case builder. Sections per subpackage, as in sea_torchrl/twins.py.
CASES: dict[str, Case] = {}
# --- sim
# --- mapping
# --- planning
