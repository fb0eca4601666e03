"""Float32 arithmetic for the numba kernels, rounded as torch's CPU ops round it.

torch's CPU ``addcmul`` and ``add(..., alpha=)`` compute ``a * b + c`` as one fused multiply-add (its
vectorised kernels call ``fmadd``), so a kernel that must reproduce them bit for bit needs a true fused
multiply-add, one rounding: :func:`fma32` is LLVM's ``llvm.fma.f32``, which compiles to the CPU's FMA
instruction and vectorises (an emulation through a float64 product rounds twice in rare cases and does
not vectorise as well).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic


@intrinsic
def fma32(typingctx, a, b, c):
    """``a * b + c`` for float32 ``a, b, c`` with one rounding (only callable from numba-compiled code)."""
    sig = types.float32(types.float32, types.float32, types.float32)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.FloatType(), [ir.FloatType()] * 3)
        return builder.call(cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f32"), args)

    return sig, codegen


@numba.njit(cache=True, inline="always")
def quotient(a, b):  # pragma: no cover - compiled; tested through the kernels against the torch ops
    """``a // b`` for integers ``0 <= a, b < 2**24`` by a float64 multiply, several times faster than an
    integer division by a variable: exact, as ``(a + 0.5) / b`` lies at least ``0.5 / b >= 2**-25`` from an
    integer and the product errs by at most ``2**24 * 2**-52``."""
    return np.int64((np.float64(a) + 0.5) * (1.0 / np.float64(b)))
