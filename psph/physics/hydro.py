"""Pressure force, artificial viscosity and the internal-energy equation.

Momentum (eq. A3, symmetric pressure term):
    dv_i/dt = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij
Internal energy (the conservative companion of A3; the total-energy eq. A4
as printed has its velocity indices swapped, docs/architecture.md section 3):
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

from psph.kernels import (CUBIC, GASPHER, GAUSSIAN, QUINTIC, WENDLAND_C2, WENDLAND_C4,
                          kernel_f, kernel_f_rows)
from psph.neighbours import (PRUNE_MIN_TARGETS, cell_candidates, cell_targets, offset_runs,
                             prune_candidates, select_within_at, square_offsets)

NO_VISCOSITY, MONAGHAN, PRESSURE_MULTIPLIED = 0, 1, 2

AV_FORMS = {"none": NO_VISCOSITY, "monaghan": MONAGHAN, "pressure_multiplied": PRESSURE_MULTIPLIED}


@njit(cache=True, inline="always")
def signal_speed(av, alpha, beta, c, mumax):
    """The Courant signal speed of a particle: c + max|mu| without viscosity, else
    c + 1.2 (alpha c + beta max|mu|) (Monaghan 1992); every force loop's."""
    if av == NO_VISCOSITY:
        return c + mumax
    return c + 1.2 * (alpha * c + beta * mumax)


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
    # Branch-free: mu and Pi of every pair, kept for approaching pairs by a
    # select.  Whether a pair approaches is a coin flip the branch predictor
    # loses about half the time; computing both and selecting gives the same
    # bits (r2 + xi2 > 0 and rho > 0, so nothing divides by zero) and makes
    # the force loop 1.1x faster (docs/performance.md).
    approaching = vdotx < 0.0
    mu_any = hi * vdotx / (r2 + xi2)
    mu = mu_any if approaching else 0.0
    visc = 0.0
    if av == MONAGHAN:
        visc_any = ((-alpha * 0.5 * (ci + cj) * mu_any + beta * mu_any * mu_any)
                    / (0.5 * (rhoi + rhoj)))
        visc = visc_any if approaching else 0.0
    return pi_r + pj_r + visc, pi_r + 0.5 * visc, abs(mu)


@njit(cache=True, inline="always")
def _longest_run(start):
    """The longest of the runs start[t]:start[t + 1] (0 when there are none)."""
    longest = 0
    for t in range(start.size - 1):
        longest = max(longest, start[t + 1] - start[t])
    return longest


@njit(inline="always")
def _pair_scratch(cap):
    """The force loop's per-pair rows, ``cap`` long: x_i - x_j (3), r^2, (dW/dr)/r,
    the neighbour's v (3), p/rho^2, c, rho and m, and the pair's terms (5)."""
    return (np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap),
            np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap),
            np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap),
            np.empty(cap), np.empty(cap))


@njit(inline="always")
def _gather_rows(px, py, pz, pos, vel, p_over_rho2, cs, rho, mass, rows, a, m, dx, dy, dz,
                 vxj, vyj, vzj, prj, csj, rhoj, mj):
    """x_i - x_j (the differences :func:`psph.neighbours.select_within` squares) and
    the fields of the rows j = ``rows[a:a + m]``, read once each into contiguous
    rows for the pair loop."""
    for k in range(m):
        j = np.uint64(rows[a + k])         # unsigned: no negative-index fix-up per access
        dx[k] = px - pos[j, 0]
        dy[k] = py - pos[j, 1]
        dz[k] = pz - pos[j, 2]
        vxj[k] = vel[j, 0]
        vyj[k] = vel[j, 1]
        vzj[k] = vel[j, 2]
        prj[k] = p_over_rho2[j]
        csj[k] = cs[j]
        rhoj[k] = rho[j]
        mj[k] = mass[j]


@njit(inline="always")
def _pair_rows(m, av, alpha, beta, xi2, hi, pi_r, vx, vy, vz, ci, rhoi, dx, dy, dz, dist2,
               f_row, vxj, vyj, vzj, prj, csj, rhoj, mj, tx, ty, tz, tu, tmu):
    """Each pair's terms: m_j F_ij (x_i - x_j) (F the momentum factor times
    (dW/dr)/r; subtracted), m_j E_ij (dW/dr)/r v_ij.x_ij (added to du/dt) and
    |mu_ij|, with the operations of one scalar pair loop."""
    for k in range(m):
        f = f_row[k]
        vdotx = (vx - vxj[k]) * dx[k] + (vy - vyj[k]) * dy[k] + (vz - vzj[k]) * dz[k]
        fmom, fen, mu = _pair_terms(av, alpha, beta, xi2, hi, pi_r, prj[k], ci, csj[k], rhoi,
                                    rhoj[k], vdotx, dist2[k])
        s = mj[k] * fmom * f
        tx[k] = s * dx[k]
        ty[k] = s * dy[k]
        tz[k] = s * dz[k]
        tu[k] = mj[k] * fen * f * vdotx
        tmu[k] = mu


@njit(cache=True, error_model="numpy")
def hydro_forces(targets, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start, dims,
                 offsets, code, dim, norm, support, av, alpha, beta, xi):
    """Accelerations, du/dt and signal speeds of the sorted rows ``targets``:
    :func:`hydro_forces_kept` selecting every target's rows itself."""
    return hydro_forces_kept(targets, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start,
                             dims, offsets, code, dim, norm, support, av, alpha, beta, xi,
                             np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32))


@njit(cache=True, error_model="numpy")
def hydro_forces_kept(targets, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start, dims,
                      offsets, code, dim, norm, support, av, alpha, beta, xi, kept_start,
                      kept_rows):
    """Accelerations, du/dt and signal speeds of the sorted rows ``targets``.

    ``kept_start``, ``kept_rows``: the rows the density pass selected for the
    same targets, cutoff and positions (:func:`psph.physics.density.density_sum_keep`),
    read instead of selecting them again; empty: select them.  Either way
    the same rows in the same order, so the same bits.

    ``xi`` is the softening of mu in units of h (xi^2 = (xi h)^2 << h^2).
    The signal speed is c_i + 1.2 (alpha c_i + beta max_j |mu_ij|), the
    Courant speed of Monaghan (1992).

    Dispatches once per call to a copy of the loop specialised to the kernel
    and dimension; every copy sums in the plain cell-by-cell order (offset
    order, ids ascending within a cell) with the same floating-point
    operations, so the results are bitwise the same whatever the copy.
    """
    if code == GASPHER:
        if dim == 3:
            return _hydro_loop(GASPHER, 3, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
        if dim == 2:
            return _hydro_loop(GASPHER, 2, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
    elif code == GAUSSIAN:
        if dim == 3:
            return _hydro_loop(GAUSSIAN, 3, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
        if dim == 2:
            return _hydro_loop(GAUSSIAN, 2, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
    elif code == CUBIC:
        if dim == 3:
            return _hydro_loop(CUBIC, 3, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
        if dim == 2:
            return _hydro_loop(CUBIC, 2, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
    elif code == QUINTIC:
        if dim == 3:
            return _hydro_loop(QUINTIC, 3, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                               cell_start, dims, offsets, norm, support, av, alpha, beta, xi,
                               kept_start, kept_rows)
    elif code == WENDLAND_C2:
        if dim == 3:
            return _hydro_loop(WENDLAND_C2, 3, targets, pos, vel, mass, h, rho, pres, cs,
                               cell_coord, cell_start, dims, offsets, norm, support, av, alpha,
                               beta, xi, kept_start, kept_rows)
    elif code == WENDLAND_C4:
        if dim == 3:
            return _hydro_loop(WENDLAND_C4, 3, targets, pos, vel, mass, h, rho, pres, cs,
                               cell_coord, cell_start, dims, offsets, norm, support, av, alpha,
                               beta, xi, kept_start, kept_rows)
    # 1D (all kernels), 2D quintic and Wendland (a copy each costs ~3 s of compile
    # time in every fresh checkout) and anything else: the generic loop
    return _hydro_loop(code, dim, targets, pos, vel, mass, h, rho, pres, cs, cell_coord,
                       cell_start, dims, offsets, norm, support, av, alpha, beta, xi, kept_start,
                       kept_rows)


@njit(inline="always", error_model="numpy")
def _hydro_loop(code, dim, targets, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start,
                dims, offsets, norm, support, av, alpha, beta, xi, kept_start, kept_rows):
    """The force loop; inlined into :func:`hydro_forces_kept` once per (code, dim).

    A target's rows are the density pass's kept rows (their r^2 recomputed
    with the selection's expression) or, without them, candidates from the
    target's cell list selected branch-free (:mod:`psph.neighbours`); their
    kernel gradients are evaluated in one vectorised loop; p / rho^2 is
    computed once per particle with the expression the pair loop used, so
    its bits are unchanged.
    """
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    vsig = np.zeros(n)
    npart = pos.shape[0]
    p_over_rho2 = np.empty(npart)
    for j in range(npart):
        p_over_rho2[j] = pres[j] / (rho[j] * rho[j])
    runs = offset_runs(offsets)
    reuse = kept_start.size > 0
    cand_row = np.empty(0 if reuse else npart, dtype=np.int64)
    cand_pos = np.empty((3, 0 if reuse else npart))
    scratch = np.empty(0 if reuse else npart, dtype=np.int32)
    rows = kept_rows if reuse else scratch
    # per-pair rows as long as the longest kept row list, or (selecting) any candidate
    # list: address space, of which the pages of the longest list become resident.
    # Allocated once: rebinding them inside the loop costs reference counting per target.
    (dx, dy, dz, dist2, f_row, vxj, vyj, vzj, prj, csj, rhoj, mj,
     tx, ty, tz, tu, tmu) = _pair_scratch(_longest_run(kept_start) if reuse else npart)
    box = np.empty(6)
    nc = 0
    group_end = 0
    for t in range(n):
        i = targets[t]
        hi = h[i]
        cut2 = (support * hi) * (support * hi)
        xi2 = (xi * hi) * (xi * hi)
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, 2]
        if reuse:
            a = kept_start[t]
            m = kept_start[t + 1] - a
        else:
            if t == group_end:
                group_end, cut2max = cell_targets(t, targets, pos, h, cell_coord, support, box)
                nc = cell_candidates(cell_coord[i, 0], cell_coord[i, 1], cell_coord[i, 2],
                                     pos, cell_start, dims, runs, cand_row, cand_pos)
                if group_end - t >= PRUNE_MIN_TARGETS:
                    nc = prune_candidates(nc, cand_row, cand_pos, box, cut2max)
            a = 0
            m = select_within_at(px, py, pz, cut2, nc, cand_row, cand_pos, rows, 0, dist2)
        # each j read once into contiguous rows; then (dW/dr)/r and every pair's
        # terms in loops without calls or branches that the compiler vectorises
        # (exp is psph.vexp's); then the sums in row order.  The same operations
        # on the same operands as one scalar loop over the pairs: the same bits.
        _gather_rows(px, py, pz, pos, vel, p_over_rho2, cs, rho, mass, rows, a, m, dx, dy, dz,
                     vxj, vyj, vzj, prj, csj, rhoj, mj)
        if reuse:
            square_offsets(m, dx, dy, dz, dist2)
        kernel_f_rows(code, dim, dist2, m, hi, norm, support, f_row)
        _pair_rows(m, av, alpha, beta, xi2, hi, p_over_rho2[i], vel[i, 0], vel[i, 1],
                   vel[i, 2], cs[i], rho[i], dx, dy, dz, dist2, f_row, vxj, vyj, vzj, prj,
                   csj, rhoj, mj, tx, ty, tz, tu, tmu)
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        mumax = 0.0
        for k in range(m):
            if dist2[k] == 0.0:
                continue                   # itself, or a coincident row
            ax -= tx[k]
            ay -= ty[k]
            az -= tz[k]
            du += tu[k]
            if tmu[k] > mumax:
                mumax = tmu[k]
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az
        dudt[t] = du
        vsig[t] = signal_speed(av, alpha, beta, cs[i], mumax)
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
