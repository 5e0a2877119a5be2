"""Smoothing kernels: cubic (M4) and quintic (M6) splines, Wendland C2 and C4,
Gaussian and the GASPHER erf kernel.

One registry, ``KERNELS``, resolved once when a scene is built (STYLE.md: one
dispatch point per swappable family).  The Numba loops never see a Python
object: they receive a :class:`KernelSpec`'s integer ``code`` and its numbers
(``norm``, ``support``) and call :func:`kernel_w` / :func:`kernel_f`, which
branch on the code.  The big loops are compiled once per (code, dimension),
so the branch folds away and their kernel pass (:func:`kernel_w_rows`,
:func:`kernel_f_rows`) vectorises; in the generic loops it is the same branch
for every pair.

Conventions (paper eq. 6-8, docs/architecture.md section 3):

* ``q = r / h``; every kernel is evaluated from ``r2 = r**2`` so that the
  GASPHER 3D kernel and the Gaussian need no square root.
* :func:`kernel_w` returns W(r, h); :func:`kernel_f` returns (dW/dr) / r, so
  the gradient is ``grad_i W_ij = kernel_f * (x_i - x_j)``.
* cubic spline: support 2h, sigma = 2/3, 10/(7 pi), 1/pi (eq. 7).
* quintic spline M6 (Schoenberg 1946; as in Price 2012, J. Comput. Phys.
  231, 759): W = sigma/h^d [(3-q)^5 - 6 (2-q)^5 + 15 (1-q)^5], each term
  only where its bracket is positive; support 3h; sigma = 1/120,
  7/(478 pi), 1/(120 pi).  For q < 1 the sum is evaluated expanded,
  66 - 60 q^2 + 30 q^4 - 10 q^5, which avoids the cancellation near q = 0.
* Wendland C2 and C4 (Wendland 1995, Adv. Comput. Math. 4, 389; forms and
  normalisations of Dehnen & Aly 2012, MNRAS 425, 1068, Table 1), with
  s = r / H and compact support H = 2h (the cubic's convention, as in Price
  2012): W = C/H^d psi(s),
  2D/3D: C2 psi = (1-s)^4 (1+4s), C = 7/pi, 21/(2 pi);
         C4 psi = (1-s)^6 (1 + 6s + 35/3 s^2), C = 9/pi, 495/(32 pi);
  1D (the Wendland functions of one dimension, psi_{2,1} and psi_{3,2}):
         C2 psi = (1-s)^3 (1+3s), C = 5/4; C4 psi = (1-s)^5 (1 + 5s + 8 s^2),
         C = 3/2.
  ``norm`` holds C / 2^d, so that W = norm / h^d psi(q/2).
* compact kernels (cubic, quintic, Wendland) have a fixed support in units of
  h and ignore ``cutoff``; only the Gaussian and GASPHER are truncated at l h.
* Gaussian: W = exp(-q^2) / (pi^(d/2) h^d) (eq. 6), truncated at l h.
* GASPHER (eq. 8): W = C_d exp(-q^2) / r^(d-1), truncated at l h; the weight
  enclosed within r is erf(r/h), so the truncation loses erfc(l).
  2D: C = 1/(pi^(3/2) h); 3D: C = 1/(2 pi^(3/2) h).  In eq. 8, h is the 1/e
  radius of exp(-q^2) (its half width at half maximum is 0.83 h, not h as the
  paper's text says); psph follows the equation.  In 1D the printed form,
  2/(sqrt(pi) h) exp(-q^2), integrates to 2 over the line: it is offered as
  ``normalisation = "printed"`` beside the unit-normalised ``"unit"`` (the
  default, see docs/method.md).
* GASPHER's W and grad W are singular at r = 0 in 2D/3D: every loop excludes
  the self pair and skips coincident pairs (r = 0) instead of producing inf.
* exp(-q^2) is :func:`psph.vexp.vexp`: libm's exp bit for bit on x86-64
  with FMA, in arithmetic the loops can vectorise.

Numba's on-disk cache of a loop in another module (density, hydro, viscosity)
is keyed on that module's file only: after editing this file, delete the
``__pycache__/*.nbi``/``*.nbc`` caches of those modules, or they keep the old
kernel (codes they do not know fall through to the cubic spline).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from psph.vexp import vexp

CUBIC, GAUSSIAN, GASPHER, QUINTIC, WENDLAND_C2, WENDLAND_C4 = 0, 1, 2, 3, 4, 5

_SQRT_PI = math.sqrt(math.pi)


@dataclass(frozen=True)
class KernelSpec:
    """A kernel resolved for one dimension: what the Numba loops receive.

    Attributes
    ----------
    name : str
        Registry key (``cubic``, ``gaussian``, ``gasper``, ``quintic``,
        ``wendland_c2``, ``wendland_c4``).
    code : int
        Integer the Numba dispatch branches on.
    dim : int
        Spatial dimension, 1, 2 or 3.
    norm : float
        Normalisation factor multiplying the shape (without the h powers).
    support : float
        Support radius in units of h: 2 for the cubic spline and the
        Wendland kernels, 3 for the quintic spline, l for the Gaussian and
        GASPHER.
    self_term : bool
        Whether summation density includes j = i (False for GASPHER only).
    """

    name: str
    code: int
    dim: int
    norm: float
    support: float
    self_term: bool

    def radius(self, h: float) -> float:
        """Interaction cutoff radius for smoothing length h."""
        return self.support * h

    def w(self, r, h):
        """Vectorised W(r, h) for plots and tests (numpy, not for loops)."""
        r = np.asarray(r, dtype=np.float64)
        return _w_array(self.code, self.dim, r * r, float(h), self.norm, self.support)

    def dwdr(self, r, h):
        """Vectorised dW/dr for plots and tests."""
        r = np.asarray(r, dtype=np.float64)
        return _f_array(self.code, self.dim, r * r, float(h), self.norm, self.support) * r


def _cubic_norm(dim: int) -> float:
    return {1: 2.0 / 3.0, 2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}[dim]


def _gaussian_norm(dim: int) -> float:
    return 1.0 / math.pi ** (dim / 2.0)


def _gasper_norm(dim: int, normalisation: str) -> float:
    if dim == 1:
        return (2.0 if normalisation == "printed" else 1.0) / _SQRT_PI
    return {2: 1.0 / math.pi**1.5, 3: 1.0 / (2.0 * math.pi**1.5)}[dim]


def _make_cubic(dim, cutoff=None, normalisation="unit", self_term=None):
    return KernelSpec("cubic", CUBIC, dim, _cubic_norm(dim), 2.0,
                      True if self_term is None else self_term)


def _make_gaussian(dim, cutoff=4.0, normalisation="unit", self_term=None):
    return KernelSpec("gaussian", GAUSSIAN, dim, _gaussian_norm(dim), float(cutoff),
                      True if self_term is None else self_term)


def _make_gasper(dim, cutoff=4.0, normalisation="unit", self_term=None):
    if self_term and dim > 1:
        raise ValueError("the GASPHER kernel is singular at r = 0 in 2D and 3D: "
                         "its self term cannot be included")
    return KernelSpec("gasper", GASPHER, dim, _gasper_norm(dim, normalisation), float(cutoff),
                      False if self_term is None else self_term)


def _quintic_norm(dim: int) -> float:
    return {1: 1.0 / 120.0, 2: 7.0 / (478.0 * math.pi), 3: 1.0 / (120.0 * math.pi)}[dim]


def _wendland_norm(code: int, dim: int) -> float:
    """Dehnen & Aly (2012) Table 1 constant C for support H, divided by 2^d (H = 2h)."""
    c = {WENDLAND_C2: {1: 5.0 / 4.0, 2: 7.0 / math.pi, 3: 21.0 / (2.0 * math.pi)},
         WENDLAND_C4: {1: 3.0 / 2.0, 2: 9.0 / math.pi, 3: 495.0 / (32.0 * math.pi)}}[code][dim]
    return c / 2.0**dim


def _make_quintic(dim, cutoff=None, normalisation="unit", self_term=None):
    return KernelSpec("quintic", QUINTIC, dim, _quintic_norm(dim), 3.0,
                      True if self_term is None else self_term)


def _make_wendland_c2(dim, cutoff=None, normalisation="unit", self_term=None):
    return KernelSpec("wendland_c2", WENDLAND_C2, dim, _wendland_norm(WENDLAND_C2, dim), 2.0,
                      True if self_term is None else self_term)


def _make_wendland_c4(dim, cutoff=None, normalisation="unit", self_term=None):
    return KernelSpec("wendland_c4", WENDLAND_C4, dim, _wendland_norm(WENDLAND_C4, dim), 2.0,
                      True if self_term is None else self_term)


#: name -> factory(dim, cutoff, normalisation, self_term) -> KernelSpec
KERNELS = {
    "cubic": _make_cubic,
    "gaussian": _make_gaussian,
    "gasper": _make_gasper,
    "quintic": _make_quintic,
    "wendland_c2": _make_wendland_c2,
    "wendland_c4": _make_wendland_c4,
}


def get_kernel(name: str, dim: int, cutoff: float = 4.0, normalisation: str = "unit",
               self_term=None) -> KernelSpec:
    """Resolve a kernel from the registry.

    Parameters
    ----------
    name : str
        One of ``KERNELS``.
    dim : int
        1, 2 or 3.
    cutoff : float, default 4
        Truncation radius l in units of h (Gaussian, GASPHER; ignored by the
        compact kernels, whose support is fixed: cubic and Wendland 2, quintic 3).
    normalisation : {"unit", "printed"}, default "unit"
        GASPHER 1D only: unit integral or the paper's printed eq. 8 (integral 2).
    self_term : bool or None
        Include j = i in summation density; None picks the kernel's default.
    """
    if name not in KERNELS:
        raise ValueError(f"unknown kernel {name!r}; accepted: {', '.join(KERNELS)}")
    if dim not in (1, 2, 3):
        raise ValueError(f"dimension must be 1, 2 or 3, got {dim!r}")
    return KERNELS[name](dim, cutoff, normalisation, self_term)


@njit(cache=True, inline="always")
def kernel_w(code, dim, r2, h, norm, support):
    """W(r, h) from r^2; zero beyond the support (eq. 6-8)."""
    q2 = r2 / (h * h)
    if q2 >= support * support:
        return 0.0
    if code == GASPHER:
        e = vexp(-q2)
        if dim == 1:
            return norm / h * e
        elif dim == 2:
            return norm / h * e / math.sqrt(r2)
        return norm / h * e / r2
    hd = h
    if dim == 2:
        hd = h * h
    elif dim == 3:
        hd = h * h * h
    if code == GAUSSIAN:
        return norm / hd * vexp(-q2)
    q = math.sqrt(q2)
    if code == QUINTIC:
        return norm / hd * _quintic_shape(q, q2)
    if code == WENDLAND_C2 or code == WENDLAND_C4:
        return norm / hd * _wendland_shape(code, dim, 0.5 * q)
    if q < 1.0:
        return norm / hd * (1.0 - 1.5 * q2 + 0.75 * q2 * q)
    t = 2.0 - q
    return norm / hd * 0.25 * t * t * t


@njit(cache=True, inline="always")
def kernel_f(code, dim, r2, h, norm, support):
    """(dW/dr) / r from r^2, so that grad_i W_ij = kernel_f * x_ij."""
    q2 = r2 / (h * h)
    if q2 >= support * support:
        return 0.0
    if code == GASPHER:
        e = vexp(-q2)
        if dim == 1:
            return -2.0 * norm / (h * h * h) * e
        elif dim == 2:
            # W = C e / r -> dW/dr = -C e (2 r^2/h^2 + 1) / r^2
            r = math.sqrt(r2)
            return -norm / h * e * (2.0 * q2 + 1.0) / (r2 * r)
        # W = C e / r^2 -> dW/dr = -2 C e (q^2 + 1) / r^3
        return -2.0 * norm / h * e * (q2 + 1.0) / (r2 * r2)
    hd = h
    if dim == 2:
        hd = h * h
    elif dim == 3:
        hd = h * h * h
    if code == GAUSSIAN:
        return -2.0 * norm / (hd * h * h) * vexp(-q2)
    q = math.sqrt(q2)
    if code == QUINTIC:
        return norm / (hd * h * h) * _quintic_slope_over_q(q, q2)
    if code == WENDLAND_C2 or code == WENDLAND_C4:
        return norm / (hd * h * h) * _wendland_slope_over_q(code, dim, 0.5 * q)
    if q < 1.0:
        # d/dq (1 - 1.5 q^2 + 0.75 q^3) / q = -3 + 2.25 q
        return norm / (hd * h * h) * (-3.0 + 2.25 * q)
    t = 2.0 - q
    if q == 0.0:
        return 0.0
    return norm / (hd * h * h) * (-0.75 * t * t / q)


@njit(cache=True, inline="always")
def _quintic_shape(q, q2):
    """M6 shape w(q), 0 <= q < 3 (unnormalised)."""
    if q < 1.0:
        # (3-q)^5 - 6 (2-q)^5 + 15 (1-q)^5, expanded
        return 66.0 + q2 * (-60.0 + q2 * (30.0 - 10.0 * q))
    t3 = 3.0 - q
    t3_2 = t3 * t3
    w = t3_2 * t3_2 * t3
    if q < 2.0:
        t2 = 2.0 - q
        t2_2 = t2 * t2
        w -= 6.0 * t2_2 * t2_2 * t2
    return w


@njit(cache=True, inline="always")
def _quintic_slope_over_q(q, q2):
    """(dw/dq) / q of the M6 shape, 0 <= q < 3; finite at q = 0."""
    if q < 1.0:
        # d/dq (66 - 60 q^2 + 30 q^4 - 10 q^5) / q
        return -120.0 + q2 * (120.0 - 50.0 * q)
    t3 = 3.0 - q
    t3_2 = t3 * t3
    d = -5.0 * t3_2 * t3_2
    if q < 2.0:
        t2 = 2.0 - q
        t2_2 = t2 * t2
        d += 30.0 * t2_2 * t2_2
    return d / q


@njit(cache=True, inline="always")
def _wendland_shape(code, dim, s):
    """Wendland psi(s), s = r / H = q / 2 < 1 (Dehnen & Aly 2012, Table 1)."""
    t = 1.0 - s
    t2 = t * t
    if code == WENDLAND_C2:
        if dim == 1:
            return t2 * t * (1.0 + 3.0 * s)
        return t2 * t2 * (1.0 + 4.0 * s)
    if dim == 1:
        return t2 * t2 * t * (1.0 + s * (5.0 + 8.0 * s))
    return t2 * t2 * t2 * (1.0 + s * (6.0 + 35.0 / 3.0 * s))


@njit(cache=True, inline="always")
def _wendland_slope_over_q(code, dim, s):
    """(d psi(q/2) / dq) / q, s = q / 2 < 1; finite at q = 0.

    d psi/ds = -12 s t^2 (1D C2), -20 s t^3 (C2), -14 s t^4 (1 + 4s) (1D C4),
    -56/3 s t^5 (1 + 5s) (C4), t = 1 - s; and (d/dq) / q = (d/ds) / (4 s).
    """
    t = 1.0 - s
    t2 = t * t
    if code == WENDLAND_C2:
        if dim == 1:
            return -3.0 * t2
        return -5.0 * t2 * t
    if dim == 1:
        return -3.5 * t2 * t2 * (1.0 + 4.0 * s)
    return -14.0 / 3.0 * t2 * t2 * t * (1.0 + 5.0 * s)


@njit(cache=True, inline="always")
def kernel_w_rows(code, dim, dist2, m, h, norm, support, out):
    """out[k] = kernel_w(dist2[k]) for k < m, in one loop without calls or branches
    that the compiler vectorises (the loops' first pass over a target's rows)."""
    for k in range(m):
        out[k] = kernel_w(code, dim, dist2[k], h, norm, support)


@njit(cache=True, inline="always")
def kernel_f_rows(code, dim, dist2, m, h, norm, support, out):
    """out[k] = kernel_f(dist2[k]) for k < m (as :func:`kernel_w_rows`)."""
    for k in range(m):
        out[k] = kernel_f(code, dim, dist2[k], h, norm, support)


@njit(cache=True, fastmath=False)
def _w_array(code, dim, r2, h, norm, support):
    out = np.empty_like(r2)
    for i in range(r2.size):
        out.flat[i] = kernel_w(code, dim, r2.flat[i], h, norm, support)
    return out


@njit(cache=True, fastmath=False)
def _f_array(code, dim, r2, h, norm, support):
    out = np.empty_like(r2)
    for i in range(r2.size):
        out.flat[i] = kernel_f(code, dim, r2.flat[i], h, norm, support)
    return out
