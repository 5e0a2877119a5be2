"""The neighbour cap (paper section 5.3): sums over the K nearest neighbours, symmetrised.

The paper limits the neighbours of its 3D GASPHER runs to 40 ("the most
important neighbours in the interpolation are the closest ones"). psph keeps
the constant h and the cutoff l h and selects, inside the cutoff, the pairs

    (i, j) with r_ij^2 <= max(R_i^2, R_j^2),

R_i just beyond particle i's K-th nearest neighbour (halfway to the next
distinct distance; R_i = the cutoff when fewer than K lie inside it).  Every particle keeps at least its K nearest, and
the pair set is symmetric: j is in i's sums exactly when i is in j's, so the
pair forces of eq. A3 (and the energy terms) still cancel pair by pair and
momentum and energy stay conserved.  Without the symmetrisation (each particle
its own K nearest) a pair would act on one particle only.

Density (eq. A10) and forces (eqs. A3, A11) over that set, with the same pair
terms as the uncapped loops (:func:`psph.physics.hydro._pair_terms`), summed in
the same fixed order (cells in offset order, ids ascending), so results stay
bitwise the same on any rank count: R_j of a ghost comes with the ghosts.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.kernels import GASPHER, kernel_f, kernel_w
from psph.neighbours import neighbours_within, walk_buffers
from psph.physics.hydro import _pair_terms, signal_speed


#: distances within this relative amount of the K-th one count as ties with it
TIE = 1e-9


@njit(cache=True, error_model="numpy")
def cap_radii2(targets, pos, h, cell_coord, cell_start, dims, offsets, support, cap):
    """R_i^2 of the sorted rows ``targets``: halfway between the K-th smallest r^2 to
    another particle inside the cutoff support h_i and the next larger one (ties with the
    K-th, within :data:`TIE`, are kept); (support h_i)^2 when no larger one is inside."""
    n = targets.size
    out = np.empty(n)
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    others = np.empty(pos.shape[0])
    for t in range(n):
        i = targets[t]
        radius = support * h[i]
        m = neighbours_within(i, radius, pos, cell_coord, cell_start, dims, runs, cand_row,
                              cand_pos, rows, dist2, state)
        cnt = 0
        for k in range(m):
            if rows[k] != i:
                others[cnt] = dist2[k]
                cnt += 1
        out[t] = radius * radius
        if cnt > cap:
            d = np.sort(others[:cnt])
            kth = d[cap - 1]
            for k in range(cap, cnt):
                if d[k] > kth * (1.0 + TIE):
                    # halfway to the next distinct distance: a pair's r^2 seen from its
                    # other end (a periodic image, shifted in the last bits) falls on the
                    # same side, so the pair set stays symmetric on lattices, whose
                    # shells are exact ties
                    out[t] = 0.5 * (kth + d[k])
                    break
    return out


@njit(cache=True, error_model="numpy")
def density_capped(targets, pos, mass, h, r2cap, cell_coord, cell_start, dims, offsets, code,
                   dim, norm, support, self_term):
    """rho_i = sum_j m_j W(r_ij, h_i) over the capped pair set (and the self term).

    ``r2cap`` is R^2 of every sorted row (owned and ghosts).  Returns the
    densities and the pair counts, in target order.
    """
    n = targets.size
    rho = np.empty(n)
    nngb = np.zeros(n, dtype=np.int64)
    singular = code == GASPHER and dim > 1
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    for t in range(n):
        i = targets[t]
        hi = h[i]
        m = neighbours_within(i, support * hi, pos, cell_coord, cell_start, dims, runs,
                              cand_row, cand_pos, rows, dist2, state)
        acc = 0.0
        cnt = 0
        for k in range(m):
            j = rows[k]
            if j == i:
                if self_term:
                    acc += mass[j] * kernel_w(code, dim, 0.0, hi, norm, support)
                continue
            r2 = dist2[k]
            if r2 > max(r2cap[i], r2cap[j]) or (r2 == 0.0 and singular):
                continue
            acc += mass[j] * kernel_w(code, dim, r2, hi, norm, support)
            cnt += 1
        rho[t] = acc
        nngb[t] = cnt
    return rho, nngb


@njit(cache=True, error_model="numpy")
def hydro_forces_capped(targets, pos, vel, mass, h, rho, pres, cs, r2cap, cell_coord,
                        cell_start, dims, offsets, code, dim, norm, support, av, alpha, beta,
                        xi):
    """Accelerations, du/dt and signal speeds over the capped pair set (as
    :func:`psph.physics.hydro.hydro_forces`, whose pair terms it uses)."""
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    vsig = np.zeros(n)
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    for t in range(n):
        i = targets[t]
        hi = h[i]
        xi2 = (xi * hi) * (xi * hi)
        pi_r = pres[i] / (rho[i] * rho[i])
        m = neighbours_within(i, support * hi, pos, cell_coord, cell_start, dims, runs,
                              cand_row, cand_pos, rows, dist2, state)
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        mumax = 0.0
        for k in range(m):
            r2 = dist2[k]
            j = rows[k]
            if r2 == 0.0 or r2 > max(r2cap[i], r2cap[j]):
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            f = kernel_f(code, dim, r2, hi, norm, support)
            vdotx = ((vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
                     + (vel[i, 2] - vel[j, 2]) * dz)
            fmom, fen, mu = _pair_terms(av, alpha, beta, xi2, hi, pi_r,
                                        pres[j] / (rho[j] * rho[j]), cs[i], cs[j], rho[i],
                                        rho[j], vdotx, r2)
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
        vsig[t] = signal_speed(av, alpha, beta, cs[i], mumax)
    return acc, dudt, vsig
