"""The ``fast`` reproducibility mode: each pair evaluated once, fastmath sums.

``[parallel] reproducibility = "fast"`` replaces the two big gather loops
(:func:`psph.physics.density.density_sum` and
:func:`psph.physics.hydro.hydro_forces`) by loops that visit every pair
within the cutoff once, on the rank's cell grid (owned particles and
ghosts): the kernel value or gradient and the pair terms are computed once
and added to both particles, with ``fastmath`` so that the compiler may
reorder and vectorise the sums.  Only owned particles are walked: a pair of
two owned particles is met once (the later cells of the grid's linear order,
and the later rows of the particle's own cell) and adds to both; a pair of an
owned particle and a ghost is met from the owned side (ghosts of every
neighbour cell) and adds to the owned one only -- the ghost's owner adds its
own half.

What it gives up: each particle's sum runs in an order set by where its
neighbours sit in the rank's grid, and fastmath reassociates it, so results
agree with the bitwise mode and between rank counts only to round-off (about
1e-13 relative per evaluation, growing as a run goes on), not to the last
bit.  Snapshots record the mode (``/Code`` attribute ``reproducibility``).

Only for constant h (the pair's support must be one), the constant-alpha
viscosity, no neighbour cap and one global time step: the scene refuses the
other combinations.  Every pair is visited once with the same r^2 test as
the gather loops (``not r^2 >= (support h)^2``): the pair sets are the same.
As in the bitwise mode, the density pass keeps the rows it visits (each
target's half of its pairs) within the same memory budget, and the force pass
reads them instead of selecting again; its pair loop gathers the neighbours'
fields and computes the pair terms in a vectorised loop before the sums.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.kernels import CUBIC, GASPHER, kernel_f_rows, kernel_w, kernel_w_rows
from psph.neighbours import (cell_candidates, offset_runs, push_candidate, select_within_at,
                             square_offsets)
from psph.physics.hydro import _gather_rows, _pair_scratch, _pair_terms, signal_speed


def half_offsets(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The neighbour-cell offsets split at (0, 0, 0) in the grid's linear order.

    Rows are (ox, oy, oz); linear order compares oz, then oy, then ox.  Returns
    (later, rest): the offsets after (0, 0, 0), whose rows are all candidates,
    and (0, 0, 0) with the offsets before it, whose ghost rows only are
    candidates; the owned rows of a particle's own cell that come after it
    are added per particle.  Each pair of owned particles is then met once.
    """
    ox, oy, oz = offsets[:, 0], offsets[:, 1], offsets[:, 2]
    later = (oz > 0) | ((oz == 0) & (oy > 0)) | ((oz == 0) & (oy == 0) & (ox > 0))
    return np.ascontiguousarray(offsets[later]), np.ascontiguousarray(offsets[~later])


def target_slots(targets: np.ndarray, npart: int) -> np.ndarray:
    """slot[row] = index of ``row`` in ``targets``, -1 for rows not computed (ghosts)."""
    slot = np.full(npart, -1, dtype=np.int64)
    slot[targets] = np.arange(targets.size)
    return slot


@njit(cache=True, error_model="numpy")
def _ghost_candidates(cx, cy, cz, pos, cell_start, dims, runs, slot, cand_row, cand_pos, nc):
    """Append the ghost rows of the cells (cx, cy, cz) + ``runs`` after ``cand_row[:nc]``."""
    for r in range(runs.shape[0]):
        y = cy + runs[r, 0]
        z = cz + runs[r, 1]
        if y < 0 or z < 0 or y >= dims[1] or z >= dims[2]:
            continue
        x0 = max(cx + runs[r, 2], 0)
        x1 = min(cx + runs[r, 3], dims[0] - 1)
        if x0 > x1:
            continue
        base = (z * dims[1] + y) * dims[0]
        for j in range(cell_start[base + x0], cell_start[base + x1 + 1]):
            if slot[j] < 0:
                nc = push_candidate(j, pos, cand_row, cand_pos, nc)
    return nc


@njit(cache=True)
def _once_buffers(npart, later, rest):
    """Scratch space of the pairs-once loops: the offset runs of both halves, the
    candidate and selection buffers, and the cached cell's state."""
    return (offset_runs(later), offset_runs(rest), np.empty(npart, dtype=np.int64),
            np.empty((3, npart)), np.empty(npart, dtype=np.int64), np.empty(npart),
            np.array([-1, -1, -1, 0, 0], dtype=np.int64))


@njit(inline="always")
def _candidates(i, cell_coord, pos, cell_start, dims, later_runs, rest_runs, slot, cand_row,
                cand_pos, state):
    """i's candidates: the later cells' rows and the other cells' ghosts (built once per
    cell, kept in ``state``), then the owned rows of i's cell after i.  Returns their count."""
    cx = cell_coord[i, 0]
    cy = cell_coord[i, 1]
    cz = cell_coord[i, 2]
    if cx != state[0] or cy != state[1] or cz != state[2]:
        nc = cell_candidates(cx, cy, cz, pos, cell_start, dims, later_runs, cand_row, cand_pos)
        state[3] = _ghost_candidates(cx, cy, cz, pos, cell_start, dims, rest_runs, slot,
                                     cand_row, cand_pos, nc)
        state[4] = cell_start[(cz * dims[1] + cy) * dims[0] + cx + 1]
        state[0] = cx
        state[1] = cy
        state[2] = cz
    nc = state[3]
    for j in range(i + 1, state[4]):
        if slot[j] >= 0:
            nc = push_candidate(j, pos, cand_row, cand_pos, nc)
    return nc


@njit(cache=True, fastmath=True, error_model="numpy")
def density_pairs_once(targets, slot, pos, mass, h, cell_coord, cell_start, dims, later, rest,
                       code, dim, norm, support, self_term, kept):
    """rho_i = sum_j m_j W_ij for the rows ``targets``, each pair once (see the module).

    Returns (rho, nngb, kept_start, kept_rows): as
    :func:`psph.physics.density.density_sum_keep`, target t's half of its pairs
    (the rows it visits) is ``kept_rows[kept_start[t]:kept_start[t + 1]]`` for
    :func:`hydro_pairs_once`, when the int32 buffer ``kept`` holds them all
    (else ``kept_start`` is empty).
    """
    if code == GASPHER and dim == 3:
        return _density_once(GASPHER, 3, targets, slot, pos, mass, h, cell_coord, cell_start,
                             dims, later, rest, norm, support, self_term, kept)
    if code == CUBIC and dim == 3:
        return _density_once(CUBIC, 3, targets, slot, pos, mass, h, cell_coord, cell_start,
                             dims, later, rest, norm, support, self_term, kept)
    return _density_once(code, dim, targets, slot, pos, mass, h, cell_coord, cell_start, dims,
                         later, rest, norm, support, self_term, kept)


@njit(inline="always", fastmath=True, error_model="numpy")
def _density_once(code, dim, targets, slot, pos, mass, h, cell_coord, cell_start, dims, later,
                  rest, norm, support, self_term, kept):
    n = targets.size
    rho = np.zeros(n)
    nngb = np.zeros(n, dtype=np.int64)
    keeping = kept.size > 0 and n > 0
    kept_start = np.zeros(n + 1 if keeping else 0, dtype=np.int64)
    at = 0
    if n == 0:
        return rho, nngb, kept_start, kept[:0]
    singular = code == GASPHER and dim > 1
    later_runs, rest_runs, cand_row, cand_pos, _, dist2, state = _once_buffers(
        pos.shape[0], later, rest)
    hh = h[targets[0]]
    cut2 = (support * hh) * (support * hh)
    w0 = kernel_w(code, dim, 0.0, hh, norm, support) if self_term else 0.0
    w_row = np.empty(pos.shape[0])
    scratch = np.empty(pos.shape[0], dtype=np.int32)
    for t in range(n):
        i = targets[t]
        nc = _candidates(i, cell_coord, pos, cell_start, dims, later_runs, rest_runs, slot,
                         cand_row, cand_pos, state)
        if keeping and at + nc > kept.size:
            keeping = False            # over the budget: the force pass selects again
        rows = kept if keeping else scratch
        a = at if keeping else 0
        m = select_within_at(pos[i, 0], pos[i, 1], pos[i, 2], cut2, nc, cand_row, cand_pos,
                             rows, a, dist2)
        if keeping:
            at += m
            kept_start[t + 1] = at
        kernel_w_rows(code, dim, dist2, m, hh, norm, support, w_row)
        acc = mass[i] * w0
        cnt = 0
        mi = mass[i]
        for k in range(m):
            r2 = dist2[k]
            if r2 == 0.0 and singular:
                continue
            j = rows[a + k]
            w = w_row[k]
            acc += mass[j] * w
            cnt += 1
            tj = slot[j]
            if tj >= 0:
                rho[tj] += mi * w
                nngb[tj] += 1
        rho[t] += acc
        nngb[t] += cnt
    if not keeping:
        return rho, nngb, kept_start[:0], kept[:0]
    return rho, nngb, kept_start, kept[:at]


@njit(cache=True, fastmath=True, error_model="numpy")
def hydro_pairs_once(targets, slot, pos, vel, mass, h, rho, pres, cs, cell_coord, cell_start,
                     dims, later, rest, code, dim, norm, support, av, alpha, beta, xi,
                     kept_start, kept_rows):
    """Accelerations, du/dt and signal speeds of ``targets``, each pair once (see the module).

    ``kept_start``, ``kept_rows``: the rows :func:`density_pairs_once` visited for
    the same targets and positions, read instead of selecting them again; empty:
    select them."""
    if code == GASPHER and dim == 3:
        return _hydro_once(GASPHER, 3, targets, slot, pos, vel, mass, h, rho, pres, cs,
                           cell_coord, cell_start, dims, later, rest, norm, support, av, alpha,
                           beta, xi, kept_start, kept_rows)
    if code == CUBIC and dim == 3:
        return _hydro_once(CUBIC, 3, targets, slot, pos, vel, mass, h, rho, pres, cs,
                           cell_coord, cell_start, dims, later, rest, norm, support, av, alpha,
                           beta, xi, kept_start, kept_rows)
    return _hydro_once(code, dim, targets, slot, pos, vel, mass, h, rho, pres, cs, cell_coord,
                       cell_start, dims, later, rest, norm, support, av, alpha, beta, xi,
                       kept_start, kept_rows)


@njit(inline="always", fastmath=True, error_model="numpy")
def _hydro_once(code, dim, targets, slot, pos, vel, mass, h, rho, pres, cs, cell_coord,
                cell_start, dims, later, rest, norm, support, av, alpha, beta, xi, kept_start,
                kept_rows):
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    mumax = np.zeros(n)
    vsig = np.zeros(n)
    if n == 0:
        return acc, dudt, vsig
    npart = pos.shape[0]
    p_over_rho2 = np.empty(npart)
    for j in range(npart):
        p_over_rho2[j] = pres[j] / (rho[j] * rho[j])
    later_runs, rest_runs, cand_row, cand_pos, _, dist2, state = _once_buffers(
        npart, later, rest)
    hh = h[targets[0]]
    cut2 = (support * hh) * (support * hh)
    xi2 = (xi * hh) * (xi * hh)
    # (the scratch's r^2 row holds |mu| here: r^2 is in _once_buffers' dist2)
    (dx, dy, dz, mu_row, f_row, vxj, vyj, vzj, prj, csj, rhoj, mj,
     gx, gy, gz, ei, ej) = _pair_scratch(npart)
    reuse = kept_start.size > 0
    rows = kept_rows if reuse else np.empty(npart, dtype=np.int32)
    for t in range(n):
        i = targets[t]
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, 2]
        if reuse:
            a = kept_start[t]
            m = kept_start[t + 1] - a
            _gather_rows(px, py, pz, pos, vel, p_over_rho2, cs, rho, mass, rows, a, m, dx, dy,
                         dz, vxj, vyj, vzj, prj, csj, rhoj, mj)
            square_offsets(m, dx, dy, dz, dist2)
        else:
            nc = _candidates(i, cell_coord, pos, cell_start, dims, later_runs, rest_runs, slot,
                             cand_row, cand_pos, state)
            a = 0
            m = select_within_at(px, py, pz, cut2, nc, cand_row, cand_pos, rows, 0, dist2)
            # as the bitwise loop: the rows' fields gathered, every pair's terms in a
            # vectorised loop, then the sums (here: to i and, scattered, to j)
            _gather_rows(px, py, pz, pos, vel, p_over_rho2, cs, rho, mass, rows, 0, m, dx, dy,
                         dz, vxj, vyj, vzj, prj, csj, rhoj, mj)
        kernel_f_rows(code, dim, dist2, m, hh, norm, support, f_row)
        pi_r = p_over_rho2[i]
        vx = vel[i, 0]
        vy = vel[i, 1]
        vz = vel[i, 2]
        ci = cs[i]
        rhoi = rho[i]
        for k in range(m):
            f = f_row[k]
            vdotx = (vx - vxj[k]) * dx[k] + (vy - vyj[k]) * dy[k] + (vz - vzj[k]) * dz[k]
            fmom, fen, mu = _pair_terms(av, alpha, beta, xi2, hh, pi_r, prj[k], ci, csj[k],
                                        rhoi, rhoj[k], vdotx, dist2[k])
            g = fmom * f
            gx[k] = g * dx[k]
            gy[k] = g * dy[k]
            gz[k] = g * dz[k]
            ei[k] = fen * f * vdotx
            # j's energy factor: p_j / rho_j^2 + Pi_ij / 2 = fmom - fen
            ej[k] = (fmom - fen) * f * vdotx
            mu_row[k] = mu
        mi = mass[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        mu_i = 0.0
        for k in range(m):
            if dist2[k] == 0.0:
                continue
            ax -= mj[k] * gx[k]
            ay -= mj[k] * gy[k]
            az -= mj[k] * gz[k]
            du += mj[k] * ei[k]
            mu = mu_row[k]
            if mu > mu_i:
                mu_i = mu
            tj = slot[rows[a + k]]
            if tj >= 0:
                acc[tj, 0] += mi * gx[k]
                acc[tj, 1] += mi * gy[k]
                acc[tj, 2] += mi * gz[k]
                dudt[tj] += mi * ej[k]
                if mu > mumax[tj]:
                    mumax[tj] = mu
        acc[t, 0] += ax
        acc[t, 1] += ay
        acc[t, 2] += az
        dudt[t] += du
        if mu_i > mumax[t]:
            mumax[t] = mu_i
    for t in range(n):
        vsig[t] = signal_speed(av, alpha, beta, cs[targets[t]], mumax[t])
    return acc, dudt, vsig
