"""Kernel normalisation, gradients and truncation, for every kernel of the registry."""
import math

import numpy as np
import pytest
from scipy import integrate, special

from psph.kernels import KERNELS, get_kernel

DIMS = (1, 2, 3)


def enclosed(kernel, h, rmax):
    """Integral of W over the ball of radius rmax (1D: the segment)."""
    d = kernel.dim
    shell = {1: lambda r: 2.0, 2: lambda r: 2 * math.pi * r, 3: lambda r: 4 * math.pi * r * r}[d]
    f = lambda r: shell(r) * float(kernel.w(np.array([r]), h)[0])
    pts = [h, 2 * h] if rmax > 2 * h else None
    val, _ = integrate.quad(f, 0.0, rmax, points=pts, epsabs=1e-14, epsrel=1e-13, limit=400)
    return val


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", DIMS)
def test_kernel_integrates_to_one(name, dim):
    # given a kernel with its default truncation, when W is integrated over space
    k = get_kernel(name, dim)
    h = 0.37
    total = enclosed(k, h, k.radius(h) * (1 - 1e-15))
    # then the integral is 1 to 1e-6 (the truncation losses are < 1e-6 at l = 4)
    assert abs(total - 1.0) < 1e-6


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
    with pytest.raises(ValueError, match="accepted: cubic, gaussian, gasper"):
        get_kernel("wendland", 3)


def test_gasper_self_term_cannot_be_included_in_3d():
    with pytest.raises(ValueError, match="singular"):
        get_kernel("gasper", 3, self_term=True)


@pytest.mark.parametrize("dim", (2, 3))
def test_gasper_is_finite_everywhere_but_zero(dim):
    k = get_kernel("gasper", dim)
    r = np.array([1e-8, 1e-4, 1.0, 3.99])
    assert np.all(np.isfinite(k.w(r, 1.0))) and np.all(np.isfinite(k.dwdr(r, 1.0)))
