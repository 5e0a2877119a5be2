"""Summation density (eq. A10): rho_i = sum_j m_j W_ij.

The self term j = i is included for the cubic spline and the Gaussian and
excluded for GASPHER (the paper's i != j; in 2D/3D W(0) is infinite).
Coincident distinct particles (r = 0) are skipped for GASPHER rather than
turned into inf; merging (section 5.2) is what removes them physically.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.kernels import GASPHER, kernel_w
from psph.neighbours import gather_candidates, offset_runs


@njit(cache=True, error_model="numpy")
def density_sum(targets, pos, mass, h, cell_coord, cell_start, dims, offsets,
                code, dim, norm, support, self_term):
    """rho_i = sum_j m_j W(r_ij, h_i) for the sorted rows ``targets`` (eq. A10).

    Returns the densities and the neighbour counts (pairs inside the support,
    self excluded), both in target order.

    Each target first gathers the rows inside its cutoff (branch-free, see
    :func:`psph.neighbours.gather_candidates`), then sums over them in that
    order: neighbour cells in offset order, ids ascending within a cell, the
    same order and the same floating-point operations as a cell-by-cell loop,
    so the sums are bitwise those of the plain cell-by-cell loop.
    """
    n = targets.size
    rho = np.empty(n)
    nngb = np.zeros(n, dtype=np.int64)
    singular = code == GASPHER and dim > 1
    runs = offset_runs(offsets)
    rows = np.empty(pos.shape[0], dtype=np.int64)
    dist2 = np.empty(pos.shape[0])
    for t in range(n):
        i = targets[t]
        hi = h[i]
        cut2 = (support * hi) * (support * hi)
        m = gather_candidates(i, pos, cut2, cell_coord, cell_start, dims, runs, rows, dist2)
        acc = 0.0
        cnt = 0
        for k in range(m):
            j = rows[k]
            if j == i:
                if self_term:
                    acc += mass[j] * kernel_w(code, dim, 0.0, hi, norm, support)
                continue
            r2 = dist2[k]
            if r2 == 0.0 and singular:
                continue
            acc += mass[j] * kernel_w(code, dim, r2, hi, norm, support)
            cnt += 1
        rho[t] = acc
        nngb[t] = cnt
    return rho, nngb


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
