"""The Sedov-Taylor point explosion: the similarity solution's shock radius, and the measured one.

A point release of energy E into a uniform gas of density rho0 and zero
pressure drives a spherical shock at (Sedov 1959, ch. IV)

    R(t) = xi0 (E t^2 / rho0)^(1/5).

With u = (2r/5t) V(s), rho = rho0 G(s), p = rho0 (2r/5t)^2 P(s), s = r / R,
the Euler equations become three linear equations for s dG/ds, s dV/ds,
s dP/ds (continuity, momentum, entropy):

    (V-1) G'          + G V'                = -3 G V
                        (V-1) V' + P'/G     = 5V/2 - V^2 - 2P/G
    -gamma (V-1) G'/G          + (V-1) P'/P = 5 - 2V

started from the strong-shock values at s = 1, G = (gamma+1)/(gamma-1),
V = P = 2/(gamma+1), and integrated inwards; energy conservation then fixes

    xi0 = (4 pi (2/5)^2 int_0^1 s^4 (G V^2 / 2 + P / (gamma-1)) ds)^(-1/5).

It gives xi0 = 1.15166 for gamma = 5/3 and 1.03277 for 1.4, the values
tabulated by Kamm & Timmes (2007, LA-UR-07-2849): 1.15167, 1.03278.
"""
from __future__ import annotations

import math

import numpy as np


def similarity_xi0(gamma: float, ln_s_min: float = -6.0, steps: int = 6000) -> float:
    """xi0 of the spherical (3D) Sedov-Taylor solution, by RK4 in ln s from the shock inwards.

    Below s = exp(-6) the integrand s^5 (...) d ln s is < 1e-7 of its total
    (P grows as s^-2, G vanishes); halving the RK4 step of 1e-3 in ln s
    changes the result by 2e-6.
    """
    g = float(gamma)
    if not g > 1.0:
        raise ValueError(f"gamma must be > 1, got {gamma!r}")

    def rates(y):
        G, V, P = y
        a = np.array([[V - 1.0, G, 0.0],
                      [0.0, V - 1.0, 1.0 / G],
                      [-g * (V - 1.0) / G, 0.0, (V - 1.0) / P]])
        b = np.array([-3.0 * G * V, 2.5 * V - V * V - 2.0 * P / G, 5.0 - 2.0 * V])
        return np.linalg.solve(a, b)

    y = np.array([(g + 1.0) / (g - 1.0), 2.0 / (g + 1.0), 2.0 / (g + 1.0)])
    d = ln_s_min / steps
    f = np.empty(steps + 1)
    for i in range(steps + 1):
        s = math.exp(i * d)
        f[i] = s**5 * (0.5 * y[0] * y[1] ** 2 + y[2] / (g - 1.0))  # s^4 ds = s^5 d ln s
        k1 = rates(y)
        k2 = rates(y + 0.5 * d * k1)
        k3 = rates(y + 0.5 * d * k2)
        k4 = rates(y + d * k3)
        y = y + d / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    integral = -d * (f.sum() - 0.5 * (f[0] + f[-1]))
    return (4.0 * math.pi * 0.16 * integral) ** -0.2


def shock_radius(energy: float, rho0: float, t: float, gamma: float) -> float:
    """R(t) = xi0 (E t^2 / rho0)^(1/5) of the spherical similarity solution."""
    return similarity_xi0(gamma) * (energy * t * t / rho0) ** 0.2


def measured_shock_radius(position, density, centre, rho0: float, bin_width: float) -> float:
    """Where the radially binned density falls through half its peak excess, from outside.

    Density is averaged in shells of ``bin_width``; the shock is where the
    mean falls below rho0 + (peak - rho0) / 2, searching from the outside and
    interpolating linearly between shell centres (the half-jump rule of
    :func:`psph.analysis.shocktube.measured_shock_position`).
    """
    r = np.linalg.norm(np.asarray(position) - np.asarray(centre), axis=1)
    edges = np.arange(0.0, r.max() + bin_width, bin_width)
    nbin = len(edges) - 1
    idx = np.minimum(np.digitize(r, edges) - 1, nbin - 1)
    count = np.bincount(idx, minlength=nbin)
    total = np.bincount(idx, weights=density, minlength=nbin)
    filled = count > 0
    mid = 0.5 * (edges[:-1] + edges[1:])[filled]
    mean = total[filled] / count[filled]
    threshold = rho0 + 0.5 * (mean.max() - rho0)
    i = np.flatnonzero(mean > threshold)[-1]
    if i + 1 == len(mid):
        return float(mid[i])
    frac = (mean[i] - threshold) / (mean[i] - mean[i + 1])
    return float(mid[i] + frac * (mid[i + 1] - mid[i]))
