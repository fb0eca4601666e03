"""Float32 arithmetic for the numba kernels, rounded as torch's CPU ops round it.

torch's CPU ``addcmul`` and ``add(..., alpha=)`` compute ``a * b + c`` as one fused multiply-add (its
vectorised kernels call ``fmadd``), so a kernel that must reproduce them bit for bit needs a true fused
multiply-add, one rounding: :func:`fma32` is LLVM's ``llvm.fma.f32``, which compiles to the CPU's FMA
instruction and vectorises (an emulation through a float64 product rounds twice in rare cases and does
not vectorise as well).
"""

from __future__ import annotations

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
