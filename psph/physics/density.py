"""Summation density (eq. A10): rho_i = sum_j m_j W_ij.

The self term j = i is included for the cubic and quintic splines, the
Wendland kernels and the Gaussian, and excluded for GASPHER (the paper's
i != j; in 2D/3D W(0) is infinite).
Coincident distinct particles (r = 0) are skipped for GASPHER rather than
turned into inf; merging (section 5.2) is what removes them physically.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from psph.kernels import (CUBIC, GASPHER, GAUSSIAN, QUINTIC, WENDLAND_C2, WENDLAND_C4,
                          kernel_w, kernel_w_rows)
from psph.neighbours import (PRUNE_MIN_TARGETS, cell_candidates, cell_targets, offset_runs,
                             prune_candidates, select_within_at)


@njit(cache=True, error_model="numpy")
def density_sum(targets, pos, mass, h, cell_coord, cell_start, dims, offsets,
                code, dim, norm, support, self_term):
    """rho_i = sum_j m_j W(r_ij, h_i) for the sorted rows ``targets`` (eq. A10).

    Returns the densities and the neighbour counts (pairs inside the support,
    self excluded), both in target order: :func:`density_sum_keep` keeping nothing.
    """
    rho, nngb, _, _ = density_sum_keep(targets, pos, mass, h, cell_coord, cell_start, dims,
                                       offsets, code, dim, norm, support, self_term,
                                       np.zeros(0, dtype=np.int32))
    return rho, nngb


#: rows kept per target by the density pass for the force pass (4 bytes each): above
#: KEEP_ROWS times the number of targets in all, nothing is kept and the force pass
#: selects its rows again (l = 3 in 3D keeps its ~95; docs/performance.md)
KEEP_ROWS = 112


#: (kept_start, kept_rows) of a pass that keeps nothing: the loops select their own rows
NOTHING_KEPT = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32))


@njit(cache=True, error_model="numpy")
def density_sum_keep(targets, pos, mass, h, cell_coord, cell_start, dims, offsets,
                     code, dim, norm, support, self_term, kept):
    """:func:`density_sum`, keeping each target's selected rows for the force pass.

    ``kept`` is an int32 buffer (reused from step to step: fresh pages cost
    a page fault each).  Returns (rho, nngb, kept_start, kept_rows): target
    t's rows inside its support (itself and coincident rows included, in the
    loops' order) are ``kept_rows[kept_start[t]:kept_start[t + 1]]``, a view
    of ``kept``, the rows the force pass
    (:func:`psph.physics.hydro.hydro_forces_kept`) would select with the same
    cutoff.  Nothing is kept (``kept_start`` empty) when ``kept`` cannot hold
    them all, or is empty.

    Dispatches once per call to a copy of the loop specialised to the kernel
    and dimension (the kernel's branches fold away).  Every copy sums over
    neighbour cells in offset order, ids ascending within a cell, with the
    floating-point operations of :func:`psph.kernels.kernel_w`: the result is
    bitwise that of the plain cell-by-cell loop, whatever the specialisation.
    """
    if code == GASPHER:
        if dim == 3:
            return _density_loop(GASPHER, 3, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
        if dim == 2:
            return _density_loop(GASPHER, 2, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
    elif code == GAUSSIAN:
        if dim == 3:
            return _density_loop(GAUSSIAN, 3, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
        if dim == 2:
            return _density_loop(GAUSSIAN, 2, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
    elif code == CUBIC:
        if dim == 3:
            return _density_loop(CUBIC, 3, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
        if dim == 2:
            return _density_loop(CUBIC, 2, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
    elif code == QUINTIC:
        if dim == 3:
            return _density_loop(QUINTIC, 3, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
    elif code == WENDLAND_C2:
        if dim == 3:
            return _density_loop(WENDLAND_C2, 3, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
    elif code == WENDLAND_C4:
        if dim == 3:
            return _density_loop(WENDLAND_C4, 3, targets, pos, mass, h, cell_coord, cell_start,
                                 dims, offsets, norm, support, self_term, kept)
    # 1D (all kernels), 2D quintic and Wendland (a copy each costs ~3 s of compile
    # time in every fresh checkout) and anything else: the generic loop, branching per pair
    return _density_loop(code, dim, targets, pos, mass, h, cell_coord, cell_start,
                         dims, offsets, norm, support, self_term, kept)


@njit(inline="always", error_model="numpy")
def _density_loop(code, dim, targets, pos, mass, h, cell_coord, cell_start, dims, offsets,
                  norm, support, self_term, kept):
    """The density loop; inlined into :func:`density_sum_keep` once per (code, dim).

    Each target selects the rows inside its cutoff from its cell's candidate
    list (built once per cell, :func:`psph.neighbours.cell_candidates`),
    evaluates W for all of them in one vectorised loop, then sums in that
    order.  The selected rows are written one target after the other into
    ``kept`` while it has room, else into a scratch row.
    """
    n = targets.size
    rho = np.empty(n)
    nngb = np.zeros(n, dtype=np.int64)
    singular = code == GASPHER and dim > 1
    runs = offset_runs(offsets)
    npart = pos.shape[0]
    cand_row = np.empty(npart, dtype=np.int64)
    cand_pos = np.empty((3, npart))
    scratch = np.empty(npart, dtype=np.int32)
    keeping = kept.size > 0
    kept_start = np.zeros(n + 1 if keeping else 0, dtype=np.int64)
    at = 0
    dist2 = np.empty(npart)
    w_row = np.empty(npart)
    box = np.empty(6)
    nc = 0
    group_end = 0
    for t in range(n):
        i = targets[t]
        if t == group_end:
            # the next targets of this cell share one candidate list, pruned to their box
            group_end, cut2max = cell_targets(t, targets, pos, h, cell_coord, support, box)
            nc = cell_candidates(cell_coord[i, 0], cell_coord[i, 1], cell_coord[i, 2], pos,
                                 cell_start, dims, runs, cand_row, cand_pos)
            if group_end - t >= PRUNE_MIN_TARGETS:
                nc = prune_candidates(nc, cand_row, cand_pos, box, cut2max)
        hi = h[i]
        cut2 = (support * hi) * (support * hi)
        if keeping and at + nc > kept.size:
            keeping = False            # over the budget: the force pass selects again
        rows = kept if keeping else scratch
        a = at if keeping else 0
        m = select_within_at(pos[i, 0], pos[i, 1], pos[i, 2], cut2, nc, cand_row, cand_pos,
                             rows, a, dist2)
        if keeping:
            at += m
            kept_start[t + 1] = at
        # W of every selected row first, in a loop without calls or branches
        # that the compiler vectorises (exp is psph.vexp's), then the sum in
        # the rows' order: the same operations as one loop doing both
        kernel_w_rows(code, dim, dist2, m, hi, norm, support, w_row)
        acc = 0.0
        cnt = 0
        for k in range(m):
            j = rows[a + k]
            if j == i:
                if self_term:
                    acc += mass[j] * kernel_w(code, dim, 0.0, hi, norm, support)
                continue
            if dist2[k] == 0.0 and singular:
                continue
            acc += mass[np.uint64(j)] * w_row[k]     # unsigned: no negative-index fix-up
            cnt += 1
        rho[t] = acc
        nngb[t] = cnt
    if not keeping:
        return rho, nngb, kept_start[:0], kept[:0]
    return rho, nngb, kept_start, kept[:at]


@njit(cache=True)
def density_sum_brute(targets, pos, mass, h, code, dim, norm, support, self_term):
    """O(N^2) twin of :func:`density_sum` (tests only): every j, no cells."""
    n = targets.size
    rho = np.empty(n)
    singular = code == GASPHER and dim > 1
    for t in range(n):
        i = targets[t]
        acc = 0.0
        for j in range(pos.shape[0]):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if j == i:
                if self_term:
                    acc += mass[j] * kernel_w(code, dim, 0.0, h[i], norm, support)
                continue
            if r2 == 0.0 and singular:
                continue
            acc += mass[j] * kernel_w(code, dim, r2, h[i], norm, support)
        rho[t] = acc
    return rho


def volume_self_term(rho_others, mass, h, dim):
    """GASPHER density with a self-consistent self term (``kernel.self_term = "volume"``).

    The paper excludes j = i, so a particle's own mass is missing from its
    density.  Spreading that mass uniformly over the particle's own volume
    V_i = m_i / rho_i (a ball, or a segment in 1D, of radius R_i) and using
    GASPHER's enclosed weight erf(R/h) gives the self contribution
    rho_i erf(R_i / h), hence

        rho_i = sum_{j != i} m_j W_ij / erfc(R_i / h),   V_i = m_i / rho_i,

    i.e. F(rho) = rho erfc(R(rho)/h) - sum_{j != i} m_j W_ij = 0, whose left
    side increases monotonically with rho; solved per particle by Newton's
    method from rho = sum_{j != i} (a fixed-point iteration oscillates at
    h ~ dx).  On a 1D lattice with h = dx it gives 0.96 of the true density
    where the plain sum gives 0.44 (benchmarks/density_lattice.py).
    """
    unit_ball = {1: 2.0, 2: math.pi, 3: 4.0 * math.pi / 3.0}[dim]
    return _volume_self_term(np.ascontiguousarray(rho_others, dtype=np.float64),
                             np.ascontiguousarray(np.broadcast_to(mass, np.shape(rho_others)),
                                                  dtype=np.float64),
                             np.ascontiguousarray(np.broadcast_to(h, np.shape(rho_others)),
                                                  dtype=np.float64), dim, unit_ball)


@njit(cache=True)
def _bisect_self_term(s, mass, h, dim, unit_ball):
    """The root of rho erfc(R(rho)/h) = s by bisection (the increasing F has one root)."""
    lo = s
    hi = 2.0 * s
    for _ in range(2000):
        x = (mass / (hi * unit_ball)) ** (1.0 / dim) / h
        if hi * math.erfc(x) >= s:
            break
        lo = hi
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        x = (mass / (mid * unit_ball)) ** (1.0 / dim) / h
        if mid * math.erfc(x) < s:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


@njit(cache=True)
def _volume_self_term(others, mass, h, dim, unit_ball):
    out = np.empty_like(others)
    two_over_sqrt_pi = 2.0 / math.sqrt(math.pi)
    for i in range(others.size):
        s = others[i]
        if not s > 0.0:
            out[i] = s
            continue
        lo = s                 # F(lo) <= 0 since erfc <= 1
        rho = s
        for _ in range(100):
            x = (mass[i] / (rho * unit_ball)) ** (1.0 / dim) / h[i]
            e = math.erfc(x)
            f = rho * e - s
            if f < 0.0:
                lo = rho
            # dF/drho = erfc(x) + (2/sqrt(pi)) exp(-x^2) x / d  (> 0)
            df = e + two_over_sqrt_pi * math.exp(-x * x) * x / dim
            if not df > 0.0:
                # a particle with only distant neighbours: erfc underflows and
                # Newton has no slope; bracket the root and bisect instead
                rho = _bisect_self_term(s, mass[i], h[i], dim, unit_ball)
                break
            new = rho - f / df
            if new <= lo:      # Newton overshot below the bracket: bisect towards it
                new = 0.5 * (lo + rho)
            if abs(new - rho) <= 1e-15 * rho:
                rho = new
                break
            rho = new
        out[i] = rho
    return out
