"""The ``fast`` reproducibility mode: each pair evaluated once, fastmath sums.

``[parallel] reproducibility = "fast"`` replaces the two big gather loops
(:func:`psph.physics.density.density_sum` and
:func:`psph.physics.hydro.hydro_forces`) by loops that visit every pair
within the cutoff once, on the rank's cell grid (owned particles and
ghosts): the kernel value or gradient and the pair terms are computed once
and added to both particles, with ``fastmath`` so that the compiler may
reorder and vectorise the sums.  A pair of two ghosts is skipped; a pair of
an owned particle and a ghost adds to the owned one only (the ghost's owner
adds its own half).

What it gives up: each particle's sum runs in an order set by where its
neighbours sit in the rank's grid, and fastmath reassociates it, so results
agree with the bitwise mode and between rank counts only to round-off (about
1e-13 relative per evaluation, growing as a run goes on), not to the last
bit.  Snapshots record the mode (``/Code`` attribute ``reproducibility``).

Only for constant h (the pair's support must be one), the constant-alpha
viscosity, no neighbour cap and one global time step: the scene refuses the
other combinations.  Every pair is visited once with the same r^2 test as
the gather loops (``not r^2 >= (support h)^2``): the pair sets are the same.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.kernels import CUBIC, GASPHER, kernel_f, kernel_w
from psph.neighbours import cell_candidates, offset_runs, select_within
from psph.physics.hydro import NO_VISCOSITY, _pair_terms


def half_offsets(offsets: np.ndarray) -> np.ndarray:
    """The neighbour-cell offsets after (0, 0, 0) in the grid's linear order.

    Rows are (ox, oy, oz); linear order compares oz, then oy, then ox.  Each
    pair of cells then meets once; pairs inside one cell are taken from the
    later rows of the cell.
    """
    ox, oy, oz = offsets[:, 0], offsets[:, 1], offsets[:, 2]
    later = (oz > 0) | ((oz == 0) & (oy > 0)) | ((oz == 0) & (oy == 0) & (ox > 0))
    return np.ascontiguousarray(offsets[later])


def target_slots(targets: np.ndarray, npart: int) -> np.ndarray:
    """slot[row] = index of ``row`` in ``targets``, -1 for rows not computed (ghosts)."""
    slot = np.full(npart, -1, dtype=np.int64)
    slot[targets] = np.arange(targets.size)
    return slot


@njit(cache=True, fastmath=True, error_model="numpy")
def density_pairs_once(targets, slot, pos, mass, h, cell_coord, cell_start, dims, half,
                       code, dim, norm, support, self_term):
    """rho_i = sum_j m_j W_ij for the rows ``targets``, each pair once (see the module)."""
    if code == GASPHER and dim == 3:
        return _density_once(GASPHER, 3, targets, slot, pos, mass, h, cell_coord, cell_start,
                             dims, half, norm, support, self_term)
    if code == CUBIC and dim == 3:
        return _density_once(CUBIC, 3, targets, slot, pos, mass, h, cell_coord, cell_start,
                             dims, half, norm, support, self_term)
    return _density_once(code, dim, targets, slot, pos, mass, h, cell_coord, cell_start, dims,
                         half, norm, support, self_term)


@njit(inline="always", fastmath=True, error_model="numpy")
def _density_once(code, dim, targets, slot, pos, mass, h, cell_coord, cell_start, dims, half,
                  norm, support, self_term):
    n = targets.size
    rho = np.zeros(n)
    nngb = np.zeros(n, dtype=np.int64)
    singular = code == GASPHER and dim > 1
    npart = pos.shape[0]
    runs = offset_runs(half)
    cand_row = np.empty(npart, dtype=np.int64)
    cand_pos = np.empty((3, npart))
    rows = np.empty(npart, dtype=np.int64)
    dist2 = np.empty(npart)
    if npart == 0:
        return rho, nngb
    hh = h[0]
    cut2 = (support * hh) * (support * hh)
    w0 = kernel_w(code, dim, 0.0, hh, norm, support)
    nc = 0
    last = (-1, -1, -1)
    cell_end = 0
    for i in range(npart):
        cell = (cell_coord[i, 0], cell_coord[i, 1], cell_coord[i, 2])
        if cell != last:
            nc = cell_candidates(cell[0], cell[1], cell[2], pos, cell_start, dims, runs,
                                 cand_row, cand_pos)
            c = (cell[2] * dims[1] + cell[1]) * dims[0] + cell[0]
            cell_end = cell_start[c + 1]
            last = cell
        ti = slot[i]
        if ti >= 0 and self_term:
            rho[ti] += mass[i] * w0
        # the later rows of i's own cell, then the later cells
        tail = cell_end - i - 1
        for k in range(tail):
            j = i + 1 + k
            cand_row[nc + k] = j
            cand_pos[0, nc + k] = pos[j, 0]
            cand_pos[1, nc + k] = pos[j, 1]
            cand_pos[2, nc + k] = pos[j, 2]
        m = select_within(pos[i, 0], pos[i, 1], pos[i, 2], cut2, nc + tail, cand_row, cand_pos,
                          rows, dist2)
        acc = 0.0
        cnt = 0
        for k in range(m):
            j = rows[k]
            tj = slot[j]
            if ti < 0 and tj < 0:
                continue
            r2 = dist2[k]
            if r2 == 0.0 and singular:
                continue
            w = kernel_w(code, dim, r2, hh, norm, support)
            if tj >= 0:
                rho[tj] += mass[i] * w
                nngb[tj] += 1
            acc += mass[j] * w
            cnt += 1
        if ti >= 0:
            rho[ti] += acc
            nngb[ti] += cnt
    return rho, nngb


@njit(cache=True, fastmath=True, error_model="numpy")
def hydro_pairs_once(targets, slot, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start,
                     dims, half, code, dim, norm, support, av, alpha, beta, xi):
    """Accelerations, du/dt and signal speeds of ``targets``, each pair once (see the module)."""
    if code == GASPHER and dim == 3:
        return _hydro_once(GASPHER, 3, targets, slot, pos, vel, mass, h, rho, pres, cs,
                           cell_coord, cell_start, dims, half, norm, support, av, alpha, beta,
                           xi)
    if code == CUBIC and dim == 3:
        return _hydro_once(CUBIC, 3, targets, slot, pos, vel, mass, h, rho, pres, cs,
                           cell_coord, cell_start, dims, half, norm, support, av, alpha, beta,
                           xi)
    return _hydro_once(code, dim, targets, slot, pos, vel, mass, h, rho, pres, cs, cell_coord,
                       cell_start, dims, half, norm, support, av, alpha, beta, xi)


@njit(inline="always", fastmath=True, error_model="numpy")
def _hydro_once(code, dim, targets, slot, pos, vel, mass, h, rho, pres, cs, cell_coord,
                cell_start, dims, half, norm, support, av, alpha, beta, xi):
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    mumax = np.zeros(n)
    vsig = np.zeros(n)
    npart = pos.shape[0]
    if npart == 0:
        return acc, dudt, vsig
    p_over_rho2 = np.empty(npart)
    for j in range(npart):
        p_over_rho2[j] = pres[j] / (rho[j] * rho[j])
    runs = offset_runs(half)
    cand_row = np.empty(npart, dtype=np.int64)
    cand_pos = np.empty((3, npart))
    rows = np.empty(npart, dtype=np.int64)
    dist2 = np.empty(npart)
    hh = h[0]
    cut2 = (support * hh) * (support * hh)
    xi2 = (xi * hh) * (xi * hh)
    nc = 0
    last = (-1, -1, -1)
    cell_end = 0
    for i in range(npart):
        cell = (cell_coord[i, 0], cell_coord[i, 1], cell_coord[i, 2])
        if cell != last:
            nc = cell_candidates(cell[0], cell[1], cell[2], pos, cell_start, dims, runs,
                                 cand_row, cand_pos)
            c = (cell[2] * dims[1] + cell[1]) * dims[0] + cell[0]
            cell_end = cell_start[c + 1]
            last = cell
        tail = cell_end - i - 1
        for k in range(tail):
            j = i + 1 + k
            cand_row[nc + k] = j
            cand_pos[0, nc + k] = pos[j, 0]
            cand_pos[1, nc + k] = pos[j, 1]
            cand_pos[2, nc + k] = pos[j, 2]
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, 2]
        m = select_within(px, py, pz, cut2, nc + tail, cand_row, cand_pos, rows, dist2)
        ti = slot[i]
        vx = vel[i, 0]
        vy = vel[i, 1]
        vz = vel[i, 2]
        pi_r = p_over_rho2[i]
        ci = cs[i]
        rhoi = rho[i]
        mi = mass[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        mu_i = 0.0
        for k in range(m):
            r2 = dist2[k]
            if r2 == 0.0:
                continue
            j = rows[k]
            tj = slot[j]
            if ti < 0 and tj < 0:
                continue
            dx = px - pos[j, 0]
            dy = py - pos[j, 1]
            dz = pz - pos[j, 2]
            f = kernel_f(code, dim, r2, hh, norm, support)
            vdotx = (vx - vel[j, 0]) * dx + (vy - vel[j, 1]) * dy + (vz - vel[j, 2]) * dz
            fmom, fen, mu = _pair_terms(av, alpha, beta, xi2, hh, pi_r, p_over_rho2[j], ci,
                                        cs[j], rhoi, rho[j], vdotx, r2)
            g = fmom * f
            mj = mass[j]
            ax -= mj * g * dx
            ay -= mj * g * dy
            az -= mj * g * dz
            du += mj * fen * f * vdotx
            if mu > mu_i:
                mu_i = mu
            if tj >= 0:
                acc[tj, 0] += mi * g * dx
                acc[tj, 1] += mi * g * dy
                acc[tj, 2] += mi * g * dz
                # j's energy factor: p_j / rho_j^2 + Pi_ij / 2 = fmom - fen
                dudt[tj] += mi * (fmom - fen) * f * vdotx
                if mu > mumax[tj]:
                    mumax[tj] = mu
        if ti >= 0:
            acc[ti, 0] += ax
            acc[ti, 1] += ay
            acc[ti, 2] += az
            dudt[ti] += du
            if mu_i > mumax[ti]:
                mumax[ti] = mu_i
    for t in range(n):
        c = cs[targets[t]]
        if av == NO_VISCOSITY:
            vsig[t] = c + mumax[t]
        else:
            vsig[t] = c + 1.2 * (alpha * c + beta * mumax[t])
    return acc, dudt, vsig
