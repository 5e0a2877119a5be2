"""Equations of state: ideal gas p = (gamma - 1) rho u, or isothermal p = c_s^2 rho.

LOCALLY_ISOTHERMAL: p = (gamma - 1) rho u with u = u_eq(x) imposed by
:mod:`psph.physics.thermal`, and the isothermal sound speed sqrt((gamma - 1) u).
"""
from __future__ import annotations

import numpy as np

IDEAL, ISOTHERMAL, LOCALLY_ISOTHERMAL = 0, 1, 2


def pressure_and_sound_speed(kind: int, gamma: float, cs_iso: float, rho, u, p_out, c_out):
    """Fill p and c_s for densities rho and specific internal energies u."""
    if kind == IDEAL:
        np.multiply(rho, u, out=p_out)
        p_out *= gamma - 1.0
        # c^2 = gamma p / rho = gamma (gamma - 1) u; u < 0 would be a bug upstream
        np.sqrt(np.maximum(u, 0.0) * (gamma * (gamma - 1.0)), out=c_out)
    elif kind == LOCALLY_ISOTHERMAL:
        np.multiply(rho, u, out=p_out)
        p_out *= gamma - 1.0
        np.sqrt(np.maximum(u, 0.0) * (gamma - 1.0), out=c_out)
    else:
        np.multiply(rho, cs_iso * cs_iso, out=p_out)
        c_out[...] = cs_iso
