"""psph.vexp: the kernels' exp is libm's bit for bit where libm is glibc's FMA build,
within 1 ulp of it elsewhere, and the loops built on it give the bits of a plain loop."""
import math
import platform
from decimal import Decimal, localcontext

import numpy as np
import pytest
from numba import njit

from psph.kernels import get_kernel
from psph.vexp import TABLE, TABLE_BITS, vexp


@njit(cache=True)
def _vexp_array(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = vexp(x[i])
    return out


@njit(cache=True)
def _libm_array(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = math.exp(x[i])
    return out


def _glibc_fma() -> bool:
    """glibc >= 2.28 (the algorithm vexp follows) on an x86-64 CPU with FMA and AVX2
    (the condition under which glibc picks its FMA build of exp)."""
    name, version = platform.libc_ver()
    if name != "glibc" or platform.machine() != "x86_64":
        return False
    if tuple(int(v) for v in version.split(".")[:2]) < (2, 28):
        return False
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return " fma " in flags and " avx2 " in flags


def _ulps(a, b):
    return np.abs(a - b) / np.spacing(np.abs(b))


def test_equals_libm_bitwise_over_the_kernels_range():
    """10^6 random x in (-512, 0], plus the kernels' typical range (-l^2, 0] for
    l = 3 and 10: where libm is glibc's FMA build, every result is its bits;
    elsewhere within 1 ulp of libm."""
    rng = np.random.default_rng(2026)
    x = np.concatenate([-rng.uniform(0.0, 512.0, 400_000), -rng.uniform(0.0, 9.0, 300_000),
                        -rng.uniform(0.0, 100.0, 300_000),
                        [0.0, -0.0, -1e-300, -2.0**-54, -2.0**-53, -1e-17, -0.5 * math.log(2),
                         -1.0, -2.0, -100.0, -400.0, -511.999]])
    ours, libm = _vexp_array(x), _libm_array(x)
    if _glibc_fma():
        assert ours.tobytes() == libm.tobytes(), f"{np.count_nonzero(ours != libm)} differ"
    else:
        assert _ulps(ours, libm).max() <= 1.0


def test_the_slow_range_and_the_ends():
    """-708 <= x <= -512 (glibc's rescaled path): within 1 ulp; x < -708: 0;
    NaN: NaN; exp(0) = exp(-0) = 1."""
    rng = np.random.default_rng(7)
    x = -rng.uniform(512.0, 708.0, 100_000)
    assert _ulps(_vexp_array(x), _libm_array(x)).max() <= 1.0
    ends = _vexp_array(np.array([-708.5, -745.0, -1e300, -np.inf, np.nan, 0.0, -0.0]))
    assert ends[:4].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert math.isnan(ends[4]) and ends[5] == 1.0 and ends[6] == 1.0


def test_table_reconstructs_two_to_the_k_over_n():
    """Entry k: s_k (the bits stored, exponent restored) and the tail t_k, with
    s_k (1 + t_k) = 2^(k/N) to 1e-30 relative (60-digit reference)."""
    n = 1 << TABLE_BITS
    with localcontext() as ctx:
        ctx.prec = 60
        ln2 = Decimal(2).ln()
        for k in range(n):
            s = TABLE[2 * k + 1:2 * k + 2].copy()
            s += k << (52 - TABLE_BITS)
            s_k = Decimal(float(s.view(np.float64)[0]))
            t_k = Decimal(float(TABLE[2 * k:2 * k + 1].view(np.float64)[0]))
            exact = (ln2 * k / n).exp()
            assert abs(s_k * (1 + t_k) - exact) / exact < Decimal("1e-30")


@pytest.mark.parametrize("name,dim", [("gasper", 3), ("gasper", 2), ("gasper", 1),
                                      ("gaussian", 3), ("gaussian", 1)])
def test_kernel_values_are_the_libm_formula(name, dim):
    """W of the exp kernels, evaluated with psph's exp, has the profile
    exp(-q^2) / r^(d-1) (numpy's exp) to 1e-14 relative over the whole support."""
    k = get_kernel(name, dim, cutoff=6.0)
    h = 0.7
    r = np.linspace(0.01, 5.9 * h, 2001)
    e = np.exp(-(r / h) ** 2)
    shape = {("gasper", 3): e / r**2, ("gasper", 2): e / r, ("gasper", 1): e,
             ("gaussian", 3): e, ("gaussian", 1): e}[(name, dim)]
    w = k.w(r, h)
    ratio = w / shape
    assert np.max(np.abs(ratio / ratio[0] - 1.0)) < 1e-14
