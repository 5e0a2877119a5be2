"""exp(x) for the kernels' loops: libm's result, in code the compiler can vectorise.

The Gaussian and GASPHER kernels evaluate exp(-q^2) for every pair.  A call
to libm's ``exp`` cannot be vectorised by numba (no vector math library on
our machines), and it hides the pair arithmetic around it from the
optimiser.  :func:`vexp` is the algorithm of glibc's ``exp`` (glibc 2.28 and
later; Szabolcs Nagy's design from Arm's optimized-routines) written as
plain numba arithmetic:

    x = k ln2 / N + r,  N = 128, |r| <= ln2 / 2N,
    exp(x) = 2^(k/N) exp(r) ~= s + s (t + r + r^2 (C2 + r C3) + r^4 (C4 + r C5)),

where 2^(k/N) = s (1 + t) comes from a table of 128 pairs (s's bits with the
exponent removed, and the tail t), k is rounded with the 1.5 * 2^52 shift,
and ln2 / N is split in two parts.  The operations are those of glibc's
x86-64 FMA build, fused where that build fuses them (``llvm.fma``), so on
x86-64 machines with FMA (every one since 2013) the result is libm's bit for
bit: against ``math.exp`` (glibc 2.36), 0 differences in 4 x 10^7 random
arguments in (-512, 0) and 10^7 in (0, 512) (``benchmarks/vexp_check.py``;
``tests/test_vexp.py`` checks 10^6 on every run).  Elsewhere it is still
the same bits on every machine and rank, within 1 ulp of libm's (the
test's bound there), which is what psph's rank-count independence needs;
it does not depend on the libm a rank happens to load.

Domain: x <= 0 is what the kernels pass (x = -q^2 > -l^2 >= -400 for every
cutoff a scene accepts).  Bitwise libm's for |x| < 512; for
-708 <= x <= -512 within 1 ulp of it (glibc rescales that range in a slow
path); 0 for x < -708 (where exp(x) < 2^-1021; subnormals are not produced);
NaN gives NaN.  Not for x >= 512.

The table is computed here, at import, from 60-digit decimal arithmetic
(``decimal``): entry k holds the bits of s_k = 2^(k/N) rounded to double
minus k << 45, and the bits of t_k = (2^(k/N) - s_k) / s_k rounded.  The seven
constants below are the algorithm's: N / ln2, the two parts of -ln2 / N, and
the polynomial's four coefficients (a minimax fit for exp(r) on |r| <= ln2 / 2N,
as published with the algorithm).

:func:`vexp` is inlined into the loops of other modules, whose numba cache is
keyed on their own files: after editing this file, delete the
``__pycache__/*.nbi``/``*.nbc`` caches under psph/, or they keep the old exp.
"""
from __future__ import annotations

import struct
from decimal import Decimal, localcontext

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

TABLE_BITS = 7
_N = 1 << TABLE_BITS
_INV_LN2_N = float.fromhex("0x1.71547652b82fep+7")        # N / ln2
_NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")    # -ln2 / N, leading bits
_NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")   # -ln2 / N, the rest
_C2 = float.fromhex("0x1.ffffffffffdbdp-2")
_C3 = float.fromhex("0x1.555555555543cp-3")
_C4 = float.fromhex("0x1.55555cf172b91p-5")
_C5 = float.fromhex("0x1.1111167a4d017p-7")
_SHIFT = float.fromhex("0x1.8p52")                         # rounds k to an integer


def _double_bits(x: float) -> int:
    return struct.unpack("<q", struct.pack("<d", x))[0]


def _table() -> np.ndarray:
    """(t_k bits, s_k bits - k << 45) for k = 0 .. N-1, int64."""
    tab = np.empty(2 * _N, dtype=np.int64)
    with localcontext() as ctx:
        ctx.prec = 60
        ln2 = Decimal(2).ln()
        for k in range(_N):
            exact = (ln2 * k / _N).exp()
            s = float(exact)                                # correctly rounded
            tab[2 * k] = _double_bits(float((exact - Decimal(s)) / Decimal(s)))
            tab[2 * k + 1] = _double_bits(s) - (k << (52 - TABLE_BITS))
    return tab


TABLE = _table()
TABLE.setflags(write=False)


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c rounded once (llvm.fma.f64)."""
    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                            "llvm.fma.f64")
        return builder.call(fn, args)
    return types.float64(types.float64, types.float64, types.float64), codegen


@intrinsic
def _as_double(typingctx, bits):
    """The float64 whose bits are the int64 ``bits``."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@intrinsic
def _as_int64(typingctx, x):
    """The bits of the float64 ``x`` as an int64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@njit(cache=True, inline="always", error_model="numpy")
def vexp(x):
    """exp(x) for x <= 0, bitwise glibc's for x > -512 on x86-64 with FMA (module doc)."""
    kd = _fma(_INV_LN2_N, x, _SHIFT)           # k + 1.5 * 2^52: k in the low bits
    ki = _as_int64(kd)
    kd = kd - _SHIFT
    r = _fma(kd, _NEG_LN2_LO_N, _fma(kd, _NEG_LN2_HI_N, x))
    idx = 2 * (ki & (_N - 1))
    tail = _as_double(TABLE[idx])
    scale = _as_double(TABLE[idx + 1] + (ki << (52 - TABLE_BITS)))
    r2 = r * r
    tmp = _fma(r2 * r2, _fma(r, _C5, _C4), _fma(r2, _fma(r, _C3, _C2), tail + r))
    y = _fma(scale, tmp, scale)
    return 0.0 if x < -708.0 else y
