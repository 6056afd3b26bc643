"""numpy's ``x**2`` on float64, bit for bit and mostly without its libm call; and the
exact powers of two ``pow2`` (the MLP's tanh scales by them).

numpy (and Python) square a float64 scalar with libm's ``pow(x, 2.0)``, which differs
from the correctly rounded ``x * x`` in about 1 of 1,000 inputs: the kernels must call
it, and it is their costliest call (Acrobot's RK4 step makes 12 of them). ``square``
calls it only where its answer could differ from ``x * x``; the multiply alone is not
numpy's and LLVM would turn ``pow(x, 2.0)`` into it, hence libm's alias ``powf64``, a
name LLVM does not know.

Why ``square`` is exact (glibc >= 2.28's pow, ARM's optimized-routines): its source
bounds the error by ulperr_exp + |y ln x| relerr_log 2^53 ULP, exp's 0.509 ULP (the
final rounding's 0.5 plus 0.009 before it) and log's relative 1.3 * 2^-68: before the
final rounding, pow(x, 2.0) is within 0.009 + 2 |ln |x|| 1.3 * 2^-15 ULP of x², which
is at most 0.0099 ULP for 2^-16 <= |x| <= 2^16 (NEAR) and 0.04 ULP for every finite
x² (|2 ln |x|| <= 710). ``e = fma(x, x, -p)`` is x² - p exactly for p = x * x (no
underflow for |x| >= TINY), and ``p + c e`` rounding to p says |e| is at most 0.5 / c of
the spacing of doubles on e's side of p: 0.4849 of it for NEAR's c = 1.03125, 0.445 for
1.125 elsewhere. pow's value before its final rounding is then within 0.4948 (0.485) of
that spacing of p and rounds to p. Everywhere else (about 3% of NEAR's inputs, 11% of
the others; NaN, infinities, tiny and huge x) ``square`` calls ``pow``. Measured: of
2 * 10^8 log-uniform x in NEAR, every one where pow differs from x * x has |e| >= 0.4918
of the spacing. Tested against numpy's own ``x**2`` on inputs where the two differ
(``tests/test_classic_envs.py``).
"""

from __future__ import annotations

import numba
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

# every kernel's compile options: IEEE arithmetic as written (no fastmath), cached
JIT = dict(fastmath=False, cache=True, error_model="numpy")

TINY = 2.0 ** -480  # x² >= 2^-960: fma's residual is a normal double, hence exact
NEAR = (2.0 ** -16, 2.0 ** 16)  # |x| where pow's error before rounding is <= 0.0099 ULP

pow64 = types.ExternalFunction("powf64", types.float64(types.float64, types.float64))


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (LLVM's ``llvm.fma``: one instruction on x86-64 with
    FMA, libm's exact ``fma`` without)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        f64 = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [f64], ir.FunctionType(f64, [f64] * 3))
        return builder.call(fn, args)
    return sig, codegen


@intrinsic
def _bits_as_float64(typingctx, bits):
    """The float64 whose IEEE bits are the int64 ``bits`` (LLVM's ``bitcast``)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return sig, codegen


@intrinsic
def _float64_bits(typingctx, x):
    """The IEEE bits of the float64 x as an int64 (LLVM's ``bitcast``)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return sig, codegen


ROUNDER = 1.5 * 2.0 ** 52  # k + ROUNDER, for an integer |k| < 2^51, has k in its low bits


@numba.njit(inline="always", **JIT)
def pow2(k):
    """2.0**k, exactly, for an integer-valued float64 k in [-1022, 1023]: k read from the
    bits of k + ROUNDER (exact) and written into the exponent field, integer operations
    only, which vectorise on AVX2 (a float -> int64 conversion vectorises only with
    AVX-512)."""
    return _bits_as_float64((_float64_bits(k + ROUNDER) - _float64_bits(ROUNDER) + 1023) << 52)


@numba.njit(inline="always", **JIT)
def is_pows_square(x, p):
    """True where p = x * x is provably libm's pow(x, 2.0) (module docstring)."""
    a = abs(x)
    c = 1.03125 if NEAR[0] <= a <= NEAR[1] else 1.125
    return a >= TINY and p + c * fma(x, x, -p) == p


@numba.njit(inline="always", **JIT)
def square(x):
    """libm's pow(x, 2.0), as numpy's and Python's float64 ``x**2`` compute it: x * x
    where that is provably pow's answer (``is_pows_square``), pow itself elsewhere."""
    p = x * x
    if is_pows_square(x, p):
        return p
    return pow64(x, 2.0)
