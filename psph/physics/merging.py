"""Merging of particles closer than a fraction of h (paper section 5.2).

Two particles a, b with r_ab < f max(h_a, h_b) (``physics.merge_distance`` = f)
become one at their centre of mass, conserving

    mass      M = m_a + m_b
    momentum  M V = m_a v_a + m_b v_b
    energy    M u = m_a u_a + m_b u_b + (1/2) mu |v_a - v_b|^2
                    + m_a (Phi_a - Phi) + m_b (Phi_b - Phi),   mu = m_a m_b / M

(the kinetic energy of the relative motion, and any external potential
energy the move to the centre of mass releases, go into heat), so the total
energy is unchanged to rounding.

Which pairs merge is decided the same way on any rank count: each particle's
partner is its nearest particle within the merging distance (ties: lower id),
and only mutual partners merge, so pairs are disjoint.  The owner of the lower
id writes the merged particle (keeping that id), the owner of the higher id
removes its particle; both see the pair, since ghosts reach twice the merging
distance beyond a rank's box.  Fixed (wall) particles never merge.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.physics.terms import Term

GHOST_FIELDS = ("position", "velocity", "mass", "internal_energy", "smoothing_length", "ids",
                "fixed")


@njit(cache=True)
def _close_pairs(pos, key, order, nx, ny, reach2):
    """Pairs (i, j), i < j, with |x_i - x_j|^2 <= reach2: every point looks in its own
    and the 26 neighbouring cells of side >= reach (``key``: each point's cell as
    (z ny + y) nx + x, ``order``: the rows sorted by key).  The cells
    (x - 1 .. x + 1, y + dy, z + dz) are consecutive keys, and as the points are
    visited in key order each of the nine such runs starts at or after the last
    one: nine pointers that only move forward, O(N) in all."""
    n = order.size
    skey = key[order]
    shift = np.empty(9, dtype=np.int64)
    for o in range(9):
        shift[o] = ((o // 3 - 1) * ny + (o % 3 - 1)) * nx - 1
    ptr = np.zeros(9, dtype=np.int64)
    out = np.empty((16, 2), dtype=np.int64)
    m = 0
    for a in range(n):
        i = order[a]
        for o in range(9):
            k0 = skey[a] + shift[o]
            b = ptr[o]
            while b < n and skey[b] < k0:
                b += 1
            ptr[o] = b
            while b < n and skey[b] <= k0 + 2:
                j = order[b]
                b += 1
                if j <= i:
                    continue
                d0 = pos[i, 0] - pos[j, 0]
                d1 = pos[i, 1] - pos[j, 1]
                d2 = pos[i, 2] - pos[j, 2]
                if d0 * d0 + d1 * d1 + d2 * d2 <= reach2:
                    if m == out.shape[0]:
                        grown = np.empty((2 * m, 2), dtype=np.int64)
                        grown[:m] = out
                        out = grown
                    out[m, 0] = i
                    out[m, 1] = j
                    m += 1
    return out[:m]


def close_pairs(pos, reach):
    """Every pair (i, j), i < j, of rows closer than ``reach`` (and some up to
    1e-6 farther): a superset of the merging candidates, found on a grid of cells
    of side reach (1 + 1e-6), in O(N log N) whatever the arrangement."""
    side = reach * (1.0 + 1e-6)
    lo = pos.min(axis=0)
    span = (pos.max(axis=0) - lo) / side + 3.0
    if not np.prod(span) < 2.0**62:
        # a set too wide for int64 cell keys (a particle far from the rest): a k-d tree
        from scipy.spatial import cKDTree

        return cKDTree(pos).query_pairs(side, output_type="ndarray")
    cell = np.floor((pos - lo) / side).astype(np.int64) + 1   # >= 1: neighbours >= 0
    nx = int(cell[:, 0].max()) + 3
    ny = int(cell[:, 1].max()) + 3
    key = (cell[:, 2] * ny + cell[:, 1]) * nx + cell[:, 0]
    order = np.argsort(key, kind="stable")
    return _close_pairs(np.ascontiguousarray(pos), key, order, nx, ny, side * side)


def mutual_pairs(pos, h, ids, fixed, fraction, dim):
    """Rows (a, b) of mutual nearest partners closer than fraction max(h_a, h_b), ids[a] < ids[b]."""
    n = len(pos)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    reach = fraction * float(h.max())
    flat = np.zeros((n, 3))
    flat[:, :dim] = pos[:, :dim]     # the axes beyond dim take no part
    cand = close_pairs(flat, reach)
    if not len(cand):
        return np.zeros((0, 2), dtype=np.int64)
    i, j = cand[:, 0], cand[:, 1]
    d = pos[i] - pos[j]
    # the loops' expression, so that every rank decides with the same bits
    r2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
    lim = fraction * np.maximum(h[i], h[j])
    ok = (r2 < lim * lim) & (ids[i] != ids[j]) & ~fixed[i] & ~fixed[j]
    i, j, r2 = i[ok], j[ok], r2[ok]
    if not len(i):
        return np.zeros((0, 2), dtype=np.int64)
    me = np.concatenate((i, j))
    other = np.concatenate((j, i))
    rr = np.concatenate((r2, r2))
    order = np.lexsort((ids[other], rr, me))
    me, other = me[order], other[order]
    first = np.ones(len(me), dtype=bool)
    first[1:] = me[1:] != me[:-1]
    best = np.full(n, -1, dtype=np.int64)
    best[me[first]] = other[first]
    a = np.flatnonzero(best >= 0)
    b = best[a]
    mutual = ids[best[b]] == ids[a]
    a, b = a[mutual], b[mutual]
    low = ids[a] < ids[b]
    return np.stack((a[low], b[low]), axis=1)


def merged_state(pa, pb, potential):
    """The merged particle of two row dicts (position, velocity, mass, internal_energy)."""
    ma, mb = pa["mass"], pb["mass"]
    m = ma + mb
    x = (ma[:, None] * pa["position"] + mb[:, None] * pb["position"]) / m[:, None]
    v = (ma[:, None] * pa["velocity"] + mb[:, None] * pb["velocity"]) / m[:, None]
    dv = pa["velocity"] - pb["velocity"]
    heat = 0.5 * (ma * mb / m) * np.sum(dv * dv, axis=1)
    phi = potential(x)
    release = ma * (potential(pa["position"]) - phi) + mb * (potential(pb["position"]) - phi)
    u = (ma * pa["internal_energy"] + mb * pb["internal_energy"] + heat + release) / m
    return x, v, m, u


class Merging(Term):
    """``physics.merging = true``; ``merge_distance`` in units of h."""

    name = "merging"
    passes = ("boundary",)

    def __init__(self, fraction: float):
        super().__init__()
        self.fraction = float(fraction)

    def boundary(self, sim, dt_half: float) -> None:
        self.count("boundary")
        s = sim.store
        hmax = sim.domain.max(float(s["smoothing_length"].max()) if s.n else 0.0)
        if not hmax > 0:
            return
        owned = {k: s[k] for k in GHOST_FIELDS}
        radius = 2.0 * self.fraction * hmax
        if sim.block is not None:
            # block steps: only particles whose steps end now merge (their states are
            # at the same time); the others are left out like walls, and neither they nor
            # walls are imported or searched (excluded rows never pair: the same pairs)
            owned["fixed"] = s["fixed"] | ~sim.at_step_end()
            mine = np.flatnonzero(~owned["fixed"])
            ghosts = sim.domain.ghost_import(owned, radius, send=~owned["fixed"])
            ext = {k: np.concatenate((owned[k][mine], ghosts[k])) for k in GHOST_FIELDS}
        else:
            mine = None
            ghosts = sim.domain.ghost_import(owned, radius)
            ext = {k: np.concatenate((owned[k], ghosts[k])) for k in GHOST_FIELDS}
        pairs = mutual_pairs(ext["position"], ext["smoothing_length"], ext["ids"],
                             ext["fixed"], self.fraction, sim.dim)
        n_mine = s.n if mine is None else mine.size  # ext's first n_mine rows are owned
        a, b = pairs[:, 0], pairs[:, 1]
        write = a[a < n_mine]                    # this rank owns the lower id: the survivor
        partner = b[a < n_mine]
        drop = b[b < n_mine]                     # this rank owns the higher id: removed
        if mine is not None:
            write_row, drop = mine[write], mine[drop]
        else:
            write_row = write
        merged = sim.domain.sum(np.array([float(write.size)]))[0]
        if not merged:
            return
        if write.size:
            rows_a = {k: ext[k][write] for k in GHOST_FIELDS}
            rows_b = {k: ext[k][partner] for k in GHOST_FIELDS}
            x, v, m, u = merged_state(rows_a, rows_b, sim.potential)
            s["position"][write_row] = x
            s["velocity"][write_row] = v
            s["mass"][write_row] = m
            s["internal_energy"][write_row] = u
        if drop.size:
            mask = np.zeros(s.n, dtype=bool)
            mask[drop] = True
            s.remove(mask)
        sim.domain.wrap(s["position"])
        sim.counters["merged_count"] = int(sim.counters.get("merged_count", 0)) + int(merged)
        # a merged particle may sit just outside its rank's box: hand it to its owner
        sim.domain.migrate(s)
