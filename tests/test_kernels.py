"""Kernel normalisation, gradients and truncation, for every kernel of the registry."""
import math

import numpy as np
import pytest
from scipy import integrate, special

from psph.kernels import KERNELS, _f_array, get_kernel
from psph.scene import resolve
from psph.simulation import Simulation

DIMS = (1, 2, 3)
#: kernels with a fixed compact support (no truncation): registry key -> support in h
COMPACT = {"cubic": 2.0, "quintic": 3.0, "wendland_c2": 2.0, "wendland_c4": 2.0}


def enclosed(kernel, h, rmax):
    """Integral of W over the ball of radius rmax (1D: the segment)."""
    d = kernel.dim
    shell = {1: lambda r: 2.0, 2: lambda r: 2 * math.pi * r, 3: lambda r: 4 * math.pi * r * r}[d]
    f = lambda r: shell(r) * float(kernel.w(np.array([r]), h)[0])
    pts = [p for p in (h, 2 * h) if p < rmax] or None
    val, _ = integrate.quad(f, 0.0, rmax, points=pts, epsabs=1e-14, epsrel=1e-13, limit=400)
    return val


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", DIMS)
def test_kernel_integrates_to_one(name, dim):
    # given a kernel with its default truncation, when W is integrated over space
    k = get_kernel(name, dim)
    h = 0.37
    total = enclosed(k, h, k.radius(h) * (1 - 1e-15))
    # then the integral is 1 to 1e-6 (the truncation losses are < 1e-6 at l = 4),
    # to 1e-12 for the compact kernels, which lose nothing
    assert abs(total - 1.0) < (1e-12 if name in COMPACT else 1e-6)


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_compact_kernels_have_their_own_support_and_ignore_the_cutoff(name):
    k = get_kernel(name, 3, cutoff=7.0)
    assert k.support == COMPACT.get(name, 7.0)


def test_printed_gasper_1d_integrates_to_two():
    # eq. 8 as printed, 2/(sqrt(pi) h) exp(-q^2), has weight 2 over the line
    k = get_kernel("gasper", 1, normalisation="printed")
    assert abs(enclosed(k, 0.05, k.radius(0.05) * (1 - 1e-15)) - 2.0) < 2e-6


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("l", (2.0, 3.0, 4.0, 6.0))
def test_gasper_truncation_loses_erfc_l(dim, l):
    # the GASPHER weight enclosed within r is erf(r/h): truncating at l h loses erfc(l)
    k = get_kernel("gasper", dim, cutoff=l)
    loss = 1.0 - enclosed(k, 1.0, l * (1 - 1e-15))
    assert abs(loss - special.erfc(l)) < 1e-8


@pytest.mark.parametrize("dim", DIMS)
def test_gaussian_truncation_loss_is_incomplete_gamma(dim):
    k = get_kernel("gaussian", dim, cutoff=3.0)
    loss = 1.0 - enclosed(k, 1.0, 3.0 * (1 - 1e-15))
    assert abs(loss - special.gammaincc(dim / 2, 9.0)) < 1e-9


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", DIMS)
def test_radial_derivative_matches_central_differences(name, dim):
    # given r away from 0 and from the cutoff, when dW/dr is compared with central differences
    k = get_kernel(name, dim)
    h = 0.8
    r = np.linspace(0.05, 0.98 * k.radius(h), 200)
    r = r[np.abs(r - k.radius(h)) > 1e-3]
    eps = 1e-5 * h
    fd = (k.w(r + eps, h) - k.w(r - eps, h)) / (2 * eps)
    an = k.dwdr(r, h)
    scale = np.abs(an).max()
    # then they agree to 1e-6 relative (relative to the local value where it is not tiny)
    rel = np.abs(fd - an) / np.maximum(np.abs(an), 1e-3 * scale)
    assert rel.max() < 1e-6


def test_unknown_kernel_is_refused_with_the_accepted_names():
    with pytest.raises(ValueError, match="accepted: cubic, gaussian, gasper, quintic, "
                                         "wendland_c2, wendland_c4$"):
        get_kernel("wendland", 3)


@pytest.mark.parametrize("name", sorted(COMPACT))
@pytest.mark.parametrize("dim", DIMS)
def test_compact_kernels_are_smooth_at_their_knots_and_vanish_at_the_support(name, dim):
    # given a compact kernel, W and dW/dr are continuous across the spline knots
    # (q = 1, 2) and go to zero at the support; (dW/dr)/r is finite at r = 0
    k = get_kernel(name, dim)
    h = 0.7
    w0 = float(k.w(np.array([0.0]), h)[0])
    slope = np.abs(k.dwdr(np.linspace(0.0, k.radius(h), 2001), h)).max()
    for q in (1.0, 2.0):
        if q < k.support:
            r = np.array([q * h * (1 - 1e-10), q * h * (1 + 1e-10)])
            assert abs(np.diff(k.w(r, h))[0]) < 1e-8 * w0
            assert abs(np.diff(k.dwdr(r, h))[0]) < 1e-8 * slope
    edge = np.array([k.radius(h) * (1 - 1e-6)])
    assert 0.0 <= k.w(edge, h)[0] < 1e-12 * w0
    assert abs(k.dwdr(edge, h)[0]) < 1e-9 * slope
    assert k.w(np.array([k.radius(h) * (1 + 1e-12)]), h)[0] == 0.0
    f = _f_array(k.code, k.dim, np.array([0.0, (1e-6 * h) ** 2]), h, k.norm, k.support)
    assert np.isfinite(f[0]) and f[0] < 0 and abs(f[0] - f[1]) < 1e-5 * abs(f[0])


@pytest.mark.parametrize("name", sorted(COMPACT))
@pytest.mark.parametrize("dim", DIMS)
def test_compact_kernels_decrease_monotonically(name, dim):
    k = get_kernel(name, dim)
    w = k.w(np.linspace(0.0, k.radius(1.0), 3001), 1.0)
    assert np.all(np.diff(w) <= 0.0) and np.all(w >= 0.0)


#: rho / rho_true - 1 that summation density gives on a perfect periodic lattice
#: (every particle the same), bounds set from the values measured in 1D, 2D and
#: 3D (docs/method.md lists them), for h = 1.2 dx and 1.5 dx; the Gaussian and
#: GASPHER truncated at l = 3.  GASPHER's paper form excludes the self term, so
#: its density is 37-62 % low (docs/method.md, "the self term").
LATTICE_BIAS = {
    "cubic": {1.2: (-2.5e-3, 2.5e-3), 1.5: (-5e-3, 5e-3)},
    "gaussian": {1.2: (-8e-4, 8e-4), 1.5: (-5e-4, 5e-4)},
    "gasper": {1.2: (-0.65, -0.45), 1.5: (-0.55, -0.35)},
    "quintic": {1.2: (-8e-5, 8e-5), 1.5: (-2.5e-4, 2.5e-4)},
    "wendland_c2": {1.2: (-2.2e-2, 2.2e-2), 1.5: (-6e-3, 6e-3)},
    "wendland_c4": {1.2: (-1.6e-2, 1.6e-2), 1.5: (-4e-3, 4e-3)},
}


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h_over_dx", (1.2, 1.5))
def test_uniform_lattice_summation_density_is_within_the_measured_bias(name, dim, h_over_dx):
    # given a scene of a perfect periodic lattice of unit density with this kernel
    n = {1: 32, 2: 16, 3: 10}[dim]
    scene = resolve({
        "scene": {"name": "lattice", "dimension": dim, "end_time": 1.0},
        # each kernel's own sum: GASPHER as the paper prints it, without a density correction
        "kernel": {"type": name, "h": h_over_dx / n, "cutoff": 3.0}
        | ({"self_term": "exclude"} if name == "gasper" else {}),
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n},
    })
    # when the simulation computes its summation density
    rho = Simulation(scene).store["density"]
    # then every particle has the same density, off from 1 by the measured bias
    assert np.ptp(rho) < 1e-13
    lo, hi = LATTICE_BIAS[name][h_over_dx]
    assert lo <= rho.mean() - 1.0 <= hi


def test_gasper_self_term_cannot_be_included_in_3d():
    with pytest.raises(ValueError, match="singular"):
        get_kernel("gasper", 3, self_term=True)


@pytest.mark.parametrize("dim", (2, 3))
def test_gasper_is_finite_everywhere_but_zero(dim):
    k = get_kernel("gasper", dim)
    r = np.array([1e-8, 1e-4, 1.0, 3.99])
    assert np.all(np.isfinite(k.w(r, 1.0))) and np.all(np.isfinite(k.dwdr(r, 1.0)))


def reference_w(name, dim, r, h):
    """W(r, h) written from the published formulas, in numpy, independently of
    psph.kernels (whose loops and O(N^2) test twins share kernel_w/kernel_f).
    ``r`` may be complex (complex-step derivative); branches go by its real part."""
    q = r / h
    qr = q.real
    pos = lambda x: np.where(x.real > 0.0, x, 0.0)
    if name == "cubic":  # Monaghan & Lattanzio (1985) M4, support 2h
        sigma = {1: 2.0 / 3.0, 2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}[dim]
        shape = np.where(qr < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, 0.25 * pos(2.0 - q) ** 3)
        return sigma / h**dim * np.where(qr < 2.0, shape, 0.0)
    if name == "quintic":  # Schoenberg M6 as in Price (2012), support 3h
        sigma = {1: 1.0 / 120.0, 2: 7.0 / (478.0 * math.pi), 3: 1.0 / (120.0 * math.pi)}[dim]
        shape = pos(3.0 - q) ** 5 - 6.0 * pos(2.0 - q) ** 5 + 15.0 * pos(1.0 - q) ** 5
        return sigma / h**dim * np.where(qr < 3.0, shape, 0.0)
    if name.startswith("wendland"):  # Dehnen & Aly (2012) Table 1, H = 2h
        big_h = 2.0 * h
        s = r / big_h
        t = pos(1.0 - s)
        if name == "wendland_c2":
            c = {1: 5.0 / 4.0, 2: 7.0 / math.pi, 3: 21.0 / (2.0 * math.pi)}[dim]
            psi = t**3 * (1 + 3 * s) if dim == 1 else t**4 * (1 + 4 * s)
        else:
            c = {1: 3.0 / 2.0, 2: 9.0 / math.pi, 3: 495.0 / (32.0 * math.pi)}[dim]
            psi = t**5 * (1 + 5 * s + 8 * s**2) if dim == 1 else t**6 * (1 + 6 * s + 35.0 / 3.0 * s**2)
        return c / big_h**dim * np.where(s.real < 1.0, psi, 0.0)
    if name == "gaussian":  # eq. 6, truncated at l h (l = 4, the default)
        return np.where(qr < 4.0, np.exp(-q**2) / (math.pi ** (dim / 2) * h**dim), 0.0)
    if name == "gasper":  # eq. 8, unit-normalised in 1D, truncated at 4 h
        c = {1: 1.0 / (math.sqrt(math.pi) * h), 2: 1.0 / (math.pi**1.5 * h),
             3: 1.0 / (2.0 * math.pi**1.5 * h)}[dim]
        return np.where(qr < 4.0, c * np.exp(-q**2) / r ** (dim - 1), 0.0)
    raise KeyError(name)


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", DIMS)
def test_kernel_values_and_slopes_match_the_published_formulas(name, dim):
    # given r from near 0 to past the support, and a knot of each spline
    k = get_kernel(name, dim)
    h = 0.6
    r = np.concatenate([np.linspace(0.01 * h, 1.05 * k.radius(h), 397), [h, 2 * h]])
    # when W and dW/dr are evaluated by psph and by the formulas (dW/dr by a
    # complex step of size 1e-30 h, exact to round-off for these analytic pieces)
    ref_w = reference_w(name, dim, r, h)
    ref_dw = reference_w(name, dim, r + 1e-30j * h, h).imag / (1e-30 * h)
    # then they agree to 1e-12 relative to the local value (measured: at most
    # 5.5e-14, the quintic's expanded inner piece); where the value is below
    # 1e-6 of the peak (near the support's edge, where relative round-off grows),
    # to 1e-18 of the peak absolute (measured: at most 3.2e-20)
    for got, ref in ((k.w(r, h), ref_w.real), (k.dwdr(r, h), ref_dw)):
        peak = np.abs(ref).max()
        assert np.all(np.abs(got - ref) <= np.maximum(1e-12 * np.abs(ref), 1e-18 * peak))
    assert np.all(k.w(r[r >= k.radius(h)], h) == 0.0)
