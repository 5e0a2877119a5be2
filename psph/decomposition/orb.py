"""Orthogonal recursive bisection (ORB) of a weighted particle set.

The rank range ``[r0, r1)`` of a node is split into ``nl = (r1 - r0) // 2``
ranks on the left and ``nr = r1 - r0 - nl`` on the right; the node's box is cut
across its longest axis where the weight on the left is closest to the
fraction ``nl / (nl + nr)`` of the node's weight. Any rank count works.

Determinism: the cut depends only on the global particle set, never on how it
is spread over ranks. Weights are quantised to integers (so every reduction
is an exact integer sum), the weighted quantile is searched in the integer
space of order-preserving float keys (so the search ends on an exact particle
coordinate after at most 64 bits of refinement) and the cut plane is placed in
the gap between two distinct particle coordinates, so no particle ever lies
on a cut and the boxes alone define which rank owns a particle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["OrbTree", "orb_decompose", "load_imbalance"]

# Bins per round of the quantile search: 8 bits of the 64-bit key per round.
_BINS = 256
_SIGN = np.uint64(1 << 63)
_KEY_NONE_LOW = np.uint64(0)  # below every finite float's key
_KEY_NONE_HIGH = np.uint64(0xFFFFFFFFFFFFFFFF)  # above every finite float's key


@dataclass(frozen=True)
class OrbTree:
    """Result of :func:`orb_decompose`: one axis-aligned box per rank.

    Attributes
    ----------
    boxes : ndarray, shape (nranks, 2, d)
        ``boxes[r, 0]`` is rank r's lower corner, ``boxes[r, 1]`` its upper
        corner. The boxes tile ``domain_lo .. domain_hi`` exactly (children
        share their cut coordinate bit for bit).
    domain_lo, domain_hi : ndarray, shape (d,)
        The global bounding box.
    node_r0, node_r1, node_axis : ndarray of int64
        Rank range and cut axis of every internal node, breadth first.
    node_cut : ndarray of float64
        Cut coordinate of every internal node: ``x < cut`` goes to the left
        ranks ``[r0, r0 + (r1 - r0) // 2)``, ``x >= cut`` to the right ones.
    """

    boxes: np.ndarray
    domain_lo: np.ndarray
    domain_hi: np.ndarray
    node_r0: np.ndarray
    node_r1: np.ndarray
    node_axis: np.ndarray
    node_cut: np.ndarray

    @property
    def nranks(self) -> int:
        """Number of ranks (boxes)."""
        return self.boxes.shape[0]

    @property
    def ndim(self) -> int:
        """Spatial dimension d."""
        return self.boxes.shape[2]

    def owner(self, positions) -> np.ndarray:
        """Rank owning each point.

        A point exactly on a cut goes to the upper (right) side. A point
        outside the domain is first clamped onto it, which gives it to the
        nearest box.

        Parameters
        ----------
        positions : array_like, shape (n, d)

        Returns
        -------
        ndarray of int64, shape (n,)
        """
        x = _clamped(positions, self.domain_lo, self.domain_hi)
        if self.nranks == 1:
            return np.zeros(x.shape[0], dtype=np.int64)
        # Child links: an internal node's index, or -(rank + 1) for a leaf.
        stride = np.int64(self.nranks + 1)
        codes = self.node_r0 * stride + self.node_r1
        order = np.argsort(codes)
        mid = self.node_r0 + (self.node_r1 - self.node_r0) // 2

        def link(c0, c1):
            inner = c1 - c0 > 1
            found = order[np.searchsorted(codes[order], c0 * stride + c1)[inner]]
            out = -(c0 + 1)
            out[inner] = found
            return out

        left = link(self.node_r0, mid)
        right = link(mid, self.node_r1)
        root = int(order[np.searchsorted(codes[order], self.nranks)])
        return _walk(x, root, left, right, self.node_axis, self.node_cut)


@njit(cache=True)
def _walk(x, root, left, right, axis, cut):
    """Descend the tree for every point: x < cut goes left."""
    n = x.shape[0]
    owner = np.empty(n, dtype=np.int64)
    for i in range(n):
        node = root
        while node >= 0:
            node = left[node] if x[i, axis[node]] < cut[node] else right[node]
        owner[i] = -node - 1
    return owner


def orb_decompose(comm, positions, weights, domain_lo, domain_hi, nranks=None) -> OrbTree:
    """Split the global particle set into one box per rank by ORB.

    Parameters
    ----------
    comm : mpi4py communicator or None
        With a communicator, ``positions``/``weights`` are this rank's share
        and the tree has ``comm.size`` boxes (collective call). With None the
        arrays are the whole set and ``nranks`` boxes are made serially.
    positions : array_like, shape (n, d), d = 1, 2 or 3
        This rank's particle positions (float64). Points outside the domain
        count as if clamped onto its surface.
    weights : array_like, shape (n,)
        Non-negative, finite costs (e.g. neighbour counts; ones for uniform).
        Quantised to integers in units of ``2**-b`` times the global maximum
        weight, ``b = min(40, 52 - ceil(log2(N + 1)))`` for N particles, so
        that every sum is exact.
    domain_lo, domain_hi : array_like, shape (d,)
        The global bounding box, ``domain_lo < domain_hi``.
    nranks : int, optional
        Required when ``comm`` is None; must equal ``comm.size`` otherwise.
        Default None.

    Returns
    -------
    OrbTree
        Identical, bit for bit, for the same global particle set whatever
        the number of ranks it is spread over and its order.
    """
    lo, hi = _domain(domain_lo, domain_hi)
    d = lo.size
    nranks = _resolve_nranks(comm, nranks)
    x = _clamped(positions, lo, hi)
    n = x.shape[0]
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"weights must have shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    keys = _float_keys(x)
    wq = _quantise_weights(comm, w)

    boxes = np.empty((nranks, 2, d))
    cuts_r0, cuts_r1, cuts_axis, cuts_cut = [], [], [], []

    # One level of the tree at a time, so every reduction covers all nodes
    # of the level at once: O(depth) rounds of communication, not O(nranks).
    r0 = np.array([0], dtype=np.int64)
    r1 = np.array([nranks], dtype=np.int64)
    blo, bhi = lo[None, :].copy(), hi[None, :].copy()
    part = np.arange(n, dtype=np.int64)  # particles still in internal nodes,
    pnode = np.zeros(n, dtype=np.int64)  # grouped by their node on this level
    while r0.size:
        leaf = r1 - r0 == 1
        boxes[r0[leaf], 0], boxes[r0[leaf], 1] = blo[leaf], bhi[leaf]
        inner = np.flatnonzero(~leaf)
        if inner.size == 0:
            break
        renumber = np.full(r0.size, -1, dtype=np.int64)
        renumber[inner] = np.arange(inner.size)
        keep = renumber[pnode] >= 0
        part, pnode = part[keep], renumber[pnode[keep]]
        r0, r1, blo, bhi = r0[inner], r1[inner], blo[inner], bhi[inner]

        axis = np.argmax(bhi - blo, axis=1)  # ties: lowest axis
        nl = (r1 - r0) // 2
        cut, order = _level_cuts(comm, keys, wq, part, pnode, axis, nl / (r1 - r0), blo, bhi)
        part = part[order]

        cuts_r0.append(r0)
        cuts_r1.append(r1)
        cuts_axis.append(axis)
        cuts_cut.append(cut)

        m = r0.size
        child_r0 = np.empty(2 * m, dtype=np.int64)
        child_r1 = np.empty(2 * m, dtype=np.int64)
        child_r0[0::2], child_r1[0::2] = r0, r0 + nl
        child_r0[1::2], child_r1[1::2] = r0 + nl, r1
        child_lo = np.repeat(blo, 2, axis=0)
        child_hi = np.repeat(bhi, 2, axis=0)
        child_hi[2 * np.arange(m), axis] = cut
        child_lo[2 * np.arange(m) + 1, axis] = cut
        # Each segment is sorted along its axis, so the right child is a
        # suffix of it and the new pnode stays non-decreasing (grouped).
        go_right = x[part, axis[pnode]] >= cut[pnode]
        pnode = 2 * pnode + go_right
        r0, r1, blo, bhi = child_r0, child_r1, child_lo, child_hi

    def cat(parts, dtype):
        return np.concatenate(parts).astype(dtype) if parts else np.empty(0, dtype)

    return OrbTree(
        boxes=boxes,
        domain_lo=lo,
        domain_hi=hi,
        node_r0=cat(cuts_r0, np.int64),
        node_r1=cat(cuts_r1, np.int64),
        node_axis=cat(cuts_axis, np.int64),
        node_cut=cat(cuts_cut, np.float64),
    )


def load_imbalance(comm, local_cost) -> float:
    """Load imbalance max / mean of the per-rank cost.

    Parameters
    ----------
    comm : mpi4py communicator or None
        With a communicator, ``local_cost`` is this rank's scalar cost
        (collective call). With None, ``local_cost`` is the array of all
        ranks' costs (e.g. per-box counts of a serial decomposition).
    local_cost : float or array_like

    Returns
    -------
    float
        max / mean; 1.0 when every cost is zero.
    """
    if comm is None:
        costs = np.atleast_1d(np.asarray(local_cost, dtype=np.float64))
        top, total, count = costs.max(), costs.sum(), costs.size
    else:
        from mpi4py import MPI

        mine = np.array([float(local_cost)])
        top, total = np.empty(1), np.empty(1)
        comm.Allreduce(mine, top, op=MPI.MAX)
        comm.Allreduce(mine, total, op=MPI.SUM)
        top, total, count = top[0], total[0], comm.Get_size()
    mean = total / count
    return float(top / mean) if mean > 0 else 1.0


# --------------------------------------------------------------------------
# internals


def _level_cuts(comm, keys, wq, part, pnode, axis, fraction, blo, bhi):
    """Cut coordinate of every internal node of one level (collective).

    ``part`` must be grouped by node (``pnode`` non-decreasing). Returns the
    cuts and the permutation of ``part`` that sorts each node's segment by
    its key along the cut axis.
    """
    m = axis.size
    k = keys[part, axis[pnode]]
    start = np.searchsorted(pnode, np.arange(m), side="left")
    stop = np.searchsorted(pnode, np.arange(m), side="right")
    # Sorting each node's contiguous segment is much cheaper than one global
    # lexsort over (node, key).
    order = np.arange(k.size)
    for j in range(m):
        order[start[j]:stop[j]] = start[j] + np.argsort(k[start[j]:stop[j]])
    k, w = k[order], wq[part[order]]
    prefix = np.concatenate(([0], np.cumsum(w, dtype=np.int64)))

    def weight_upto(edges):
        """Local weight with key <= edge, per node and edge (m, nedges)."""
        out = np.empty(edges.shape, dtype=np.int64)
        for j in range(m):
            pos = start[j] + np.searchsorted(k[start[j]:stop[j]], edges[j], side="right")
            out[j] = prefix[pos] - prefix[start[j]]
        return out

    total = _allreduce(comm, prefix[stop] - prefix[start], "sum")
    target = total * fraction  # exact integers (< 2**53), same on every rank

    # Bracket search for v, the smallest key with weight(key <= v) >= target:
    # invariant weight(<= a) < target <= weight(<= b). Key 0 is below every
    # finite float and the all-ones key above every one.
    a = np.full(m, _KEY_NONE_LOW, dtype=np.uint64)
    b = np.full(m, _KEY_NONE_HIGH, dtype=np.uint64)
    wa = np.zeros(m, dtype=np.int64)
    wb = total.copy()
    live = total > 0
    steps = np.arange(1, _BINS, dtype=np.uint64)
    while np.any(live & (b - a > 1)):
        width = b - a
        step = np.maximum(width // np.uint64(_BINS), np.uint64(1))
        edges = np.minimum(a[:, None] + step[:, None] * steps[None, :], b[:, None])
        upto = _allreduce(comm, weight_upto(edges), "sum")
        reached = upto >= target[:, None]
        any_reached = reached.any(axis=1)
        j = np.argmax(reached, axis=1)
        rows = np.arange(m)
        new_b = np.where(any_reached, edges[rows, j], b)
        new_wb = np.where(any_reached, upto[rows, j], wb)
        below = np.where(any_reached, j - 1, _BINS - 2)
        has_below = below >= 0
        safe = np.maximum(below, 0)
        new_a = np.where(has_below, edges[rows, safe], a)
        new_wa = np.where(has_below, upto[rows, safe], wa)
        a, b, wa, wb = (np.where(live, new, old) for new, old in
                        ((new_a, a), (new_b, b), (new_wa, wa), (new_wb, wb)))
    v = b

    # Cut just below v (v goes right) or just above it (v goes left),
    # whichever leaves the left weight closer to the target.
    lo_ax = blo[np.arange(m), axis]
    hi_ax = bhi[np.arange(m), axis]
    v_x = _key_floats(v)
    cut_below = np.abs(wa - target) <= np.abs(wb - target)
    # x >= cut goes right, so a particle on the box's upper face cannot be
    # sent left: there the cut must stay below v.
    cut_below |= v_x >= hi_ax

    # Nearest distinct particle keys either side of v, to cut mid-gap.
    neighbours = np.empty((m, 2), dtype=np.uint64)
    for j in range(m):
        kj = k[start[j]:stop[j]]
        i_below = np.searchsorted(kj, v[j], side="left") - 1
        i_above = np.searchsorted(kj, v[j], side="right")
        neighbours[j, 0] = kj[i_below] if i_below >= 0 else _KEY_NONE_LOW
        # Complemented so that one MAX reduction finds the minimum above v.
        neighbours[j, 1] = ~kj[i_above] if i_above < kj.size else _KEY_NONE_LOW
    neighbours = _allreduce(comm, neighbours, "max")
    key_below = neighbours[:, 0]
    key_above = ~neighbours[:, 1]

    left_key = np.where(cut_below, key_below, v)
    right_key = np.where(cut_below, v, key_above)
    left_x = np.where(left_key == _KEY_NONE_LOW, lo_ax, _key_floats(left_key))
    right_x = np.where(right_key == _KEY_NONE_HIGH, hi_ax, _key_floats(right_key))
    cut = left_x + 0.5 * (right_x - left_x)
    # Adjacent floats: the midpoint rounds onto left_x; the cut must be > it.
    cut = np.where(cut > left_x, cut, right_x)
    # Weightless nodes (e.g. more ranks than particles) are halved in space.
    return np.where(live, cut, lo_ax + 0.5 * (hi_ax - lo_ax)), order


def _allreduce(comm, array, op):
    """Elementwise reduction of a numpy array over ranks; identity if serial."""
    array = np.ascontiguousarray(array)
    if comm is None:
        return array.copy()
    from mpi4py import MPI

    mpi_op = {"sum": MPI.SUM, "max": MPI.MAX, "min": MPI.MIN}[op]
    if array.dtype == np.uint64:
        # With the datatype inferred from a numpy uint64 buffer ('L'), MAX
        # compared signed (Open MPI 4.1.4, mpi4py 4.1.2). Flipping the sign
        # bit maps uint64 order onto int64 order exactly, on any MPI.
        if op == "sum":
            raise ValueError("uint64 sums are not used")
        signed = (array ^ _SIGN).view(np.int64)
        out = np.empty_like(signed)
        comm.Allreduce(signed, out, op=mpi_op)
        return out.view(np.uint64) ^ _SIGN
    out = np.empty_like(array)
    comm.Allreduce(array, out, op=mpi_op)
    return out


def _quantise_weights(comm, w):
    """Integer weights whose global sum is exact and below 2**53."""
    count = int(_allreduce(comm, np.array([w.size], dtype=np.int64), "sum")[0])
    wmax = float(_allreduce(comm, np.array([w.max() if w.size else 0.0]), "max")[0])
    if wmax == 0.0:
        return np.ones(w.size, dtype=np.int64)
    bits = min(40, 52 - int(np.ceil(np.log2(count + 1))))
    return np.rint(w * (2.0**bits / wmax)).astype(np.int64)


def _float_keys(x):
    """Order-preserving map of finite float64 values to uint64 keys."""
    bits = np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)
    negative = (bits & _SIGN) != 0
    return np.where(negative, ~bits, bits | _SIGN)


def _key_floats(keys):
    """Inverse of :func:`_float_keys`."""
    keys = np.asarray(keys, dtype=np.uint64)
    bits = np.where((keys & _SIGN) != 0, keys ^ _SIGN, ~keys)
    return bits.view(np.float64)


def _clamped(positions, lo, hi):
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != lo.size:
        raise ValueError(f"positions must have shape (n, {lo.size}), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("positions must be finite")
    # + 0.0 turns -0.0 into +0.0, so equal coordinates get equal keys.
    return np.clip(x, lo, hi) + 0.0


def _domain(domain_lo, domain_hi):
    lo = np.array(domain_lo, dtype=np.float64).reshape(-1)
    hi = np.array(domain_hi, dtype=np.float64).reshape(-1)
    if lo.size not in (1, 2, 3) or hi.shape != lo.shape:
        raise ValueError("domain_lo and domain_hi must both have length 1, 2 or 3")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError("the domain must be finite with domain_lo < domain_hi")
    return lo + 0.0, hi + 0.0


def _resolve_nranks(comm, nranks):
    if comm is None:
        if nranks is None or int(nranks) < 1:
            raise ValueError("nranks >= 1 is required when comm is None")
        return int(nranks)
    size = comm.Get_size()
    if nranks is not None and int(nranks) != size:
        raise ValueError(f"nranks={nranks} differs from comm size {size}")
    return size
