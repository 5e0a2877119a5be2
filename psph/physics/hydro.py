"""Pressure force, artificial viscosity and the internal-energy equation.

Momentum (eq. A3, symmetric pressure term):
    dv_i/dt = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij
Internal energy (the conservative companion of A3; the total-energy eq. A4
as printed has its velocity indices swapped, DESIGN.md section 3):
    du_i/dt = sum_j m_j (p_i/rho_i^2 + Pi_ij/2) v_ij . grad_i W_ij
Artificial viscosity, Monaghan (1992), for approaching pairs (v_ij.x_ij < 0):
    mu_ij = h v_ij.x_ij / (r_ij^2 + xi^2 h^2),
    Pi_ij = (-alpha cbar_ij mu_ij + beta mu_ij^2) / rhobar_ij.
The paper's eq. A11 prints eta = alpha mu + beta mu^2 with mu < 0 when
approaching, which would be anti-dissipative; the linear term's sign is
corrected here.  The paper's pressure-multiplied form (eq. A13) is the option
``PRESSURE_MULTIPLIED``: (p_i/rho_i^2 + p_j/rho_j^2)(1 + eta_ij) with
eta = -alpha mu' + beta mu'^2, mu' = 2 h v.x / ((c_i + c_j)(r^2 + xi^2)) (A12),
and the energy equation gets (p_i/rho_i^2)(1 + eta_ij), so energy is
conserved pair by pair in both forms.

Each particle's sums are gathered over its own neighbours (no pair-symmetric
scatter), so the result for particle i does not depend on which rank holds j.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.kernels import kernel_f

NO_VISCOSITY, MONAGHAN, PRESSURE_MULTIPLIED = 0, 1, 2

AV_FORMS = {"none": NO_VISCOSITY, "monaghan": MONAGHAN, "pressure_multiplied": PRESSURE_MULTIPLIED}


@njit(cache=True, inline="always")
def _pair_terms(av, alpha, beta, xi2, hi, pi_r, pj_r, ci, cj, rhoi, rhoj, vdotx, r2):
    """(momentum factor, energy factor of i, |mu|) for one pair."""
    if av == PRESSURE_MULTIPLIED:
        eta = 0.0
        mu = 0.0
        if vdotx < 0.0:
            mu = 2.0 * hi * vdotx / ((ci + cj) * (r2 + xi2))
            eta = -alpha * mu + beta * mu * mu
        return (pi_r + pj_r) * (1.0 + eta), pi_r * (1.0 + eta), abs(mu) * 0.5 * (ci + cj)
    visc = 0.0
    mu = 0.0
    if av == MONAGHAN and vdotx < 0.0:
        mu = hi * vdotx / (r2 + xi2)
        visc = (-alpha * 0.5 * (ci + cj) * mu + beta * mu * mu) / (0.5 * (rhoi + rhoj))
    elif vdotx < 0.0:
        mu = hi * vdotx / (r2 + xi2)
    return pi_r + pj_r + visc, pi_r + 0.5 * visc, abs(mu)


@njit(cache=True)
def hydro_forces(targets, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start, dims,
                 offsets, code, dim, norm, support, av, alpha, beta, xi):
    """Accelerations, du/dt and signal speeds of the sorted rows ``targets``.

    ``xi`` is the softening of mu in units of h (xi^2 = (xi h)^2 << h^2).
    The signal speed is c_i + 1.2 (alpha c_i + beta max_j |mu_ij|), the
    Courant speed of Monaghan (1992).
    """
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    vsig = np.zeros(n)
    for t in range(n):
        i = targets[t]
        hi = h[i]
        cut2 = (support * hi) * (support * hi)
        xi2 = (xi * hi) * (xi * hi)
        pi_r = pres[i] / (rho[i] * rho[i])
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        mumax = 0.0
        for o in range(offsets.shape[0]):
            cx = cell_coord[i, 0] + offsets[o, 0]
            cy = cell_coord[i, 1] + offsets[o, 1]
            cz = cell_coord[i, 2] + offsets[o, 2]
            if cx < 0 or cy < 0 or cz < 0 or cx >= dims[0] or cy >= dims[1] or cz >= dims[2]:
                continue
            c = (cz * dims[1] + cy) * dims[0] + cx
            for j in range(cell_start[c], cell_start[c + 1]):
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                dz = pos[i, 2] - pos[j, 2]
                r2 = dx * dx + dy * dy + dz * dz
                if r2 >= cut2 or r2 == 0.0:
                    continue
                f = kernel_f(code, dim, r2, hi, norm, support)
                dvx = vel[i, 0] - vel[j, 0]
                dvy = vel[i, 1] - vel[j, 1]
                dvz = vel[i, 2] - vel[j, 2]
                vdotx = dvx * dx + dvy * dy + dvz * dz
                pj_r = pres[j] / (rho[j] * rho[j])
                fmom, fen, mu = _pair_terms(av, alpha, beta, xi2, hi, pi_r, pj_r, cs[i], cs[j],
                                            rho[i], rho[j], vdotx, r2)
                s = mass[j] * fmom * f
                ax -= s * dx
                ay -= s * dy
                az -= s * dz
                du += mass[j] * fen * f * vdotx
                if mu > mumax:
                    mumax = mu
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az
        dudt[t] = du
        if av == NO_VISCOSITY:
            vsig[t] = cs[i] + mumax
        else:
            vsig[t] = cs[i] + 1.2 * (alpha * cs[i] + beta * mumax)
    return acc, dudt, vsig


@njit(cache=True)
def hydro_forces_brute(targets, pos, vel, mass, h, rho, pres, cs, code, dim, norm, support,
                       av, alpha, beta, xi):
    """O(N^2) twin of :func:`hydro_forces` (tests only)."""
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    for t in range(n):
        i = targets[t]
        hi = h[i]
        xi2 = (xi * hi) * (xi * hi)
        pi_r = pres[i] / (rho[i] * rho[i])
        for j in range(pos.shape[0]):
            d = pos[i] - pos[j]
            r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            if r2 == 0.0:
                continue
            f = kernel_f(code, dim, r2, hi, norm, support)
            if f == 0.0:
                continue
            dv = vel[i] - vel[j]
            vdotx = dv[0] * d[0] + dv[1] * d[1] + dv[2] * d[2]
            pj_r = pres[j] / (rho[j] * rho[j])
            fmom, fen, mu = _pair_terms(av, alpha, beta, xi2, hi, pi_r, pj_r, cs[i], cs[j],
                                        rho[i], rho[j], vdotx, r2)
            for k in range(3):
                acc[t, k] -= mass[j] * fmom * f * d[k]
            dudt[t] += mass[j] * fen * f * vdotx
    return acc, dudt
