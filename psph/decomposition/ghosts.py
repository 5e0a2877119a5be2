"""Ghost (halo) selection, ghost exchange and particle migration.

A rank imports every particle, periodic images included, whose distance to
its ORB box is below the interaction cutoff. The selection is a plain Numba
loop; the exchanges are mpi4py buffer collectives (``Alltoall`` for counts,
``Alltoallv`` for rows) on contiguous numpy arrays. ``comm=None`` stands for
a run on one rank: the tree must then have a single box, and the only ghosts
are the periodic self-images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .orb import OrbTree

__all__ = ["GhostPlan", "ghost_candidates", "ghost_exchange_plan", "exchange_arrays", "migrate"]


@njit(cache=True)
def _scan_images(positions, box_lo, box_hi, cutoff2, periods, exclude_inside, out_index, out_shift, fill):
    """Count (fill=False) or write (fill=True) the ghost images; returns count."""
    n, d = positions.shape
    excess2 = np.empty((d, 3))
    # Per axis, the shift choices (0/1/2 = -L/0/+L, increasing) that can
    # still be within the cutoff: far particles are rejected after 3 d tests.
    choice = np.empty((d, 3), dtype=np.int64)
    nchoice = np.empty(d, dtype=np.int64)
    digit = np.empty(d, dtype=np.int64)
    count = 0
    for i in range(n):
        reachable = True
        for a in range(d):
            nchoice[a] = 0
            for s in range(3):
                if s != 1 and periods[a] == 0.0:
                    continue
                y = positions[i, a] + (s - 1) * periods[a]
                e = max(box_lo[a] - y, y - box_hi[a], 0.0)
                if e * e < cutoff2:
                    excess2[a, s] = e * e
                    choice[a, nchoice[a]] = s
                    nchoice[a] += 1
            if nchoice[a] == 0:
                reachable = False
                break
        if not reachable:
            continue
        # Odometer over the choices, last axis fastest: lexicographic order
        # of the shift vector.
        for a in range(d):
            digit[a] = 0
        while True:
            dist2 = 0.0
            zero_shift = True
            for a in range(d):
                s = choice[a, digit[a]]
                dist2 += excess2[a, s]
                if s != 1:
                    zero_shift = False
            if dist2 < cutoff2 and not (exclude_inside and zero_shift and dist2 == 0.0):
                if fill:
                    out_index[count] = i
                    for a in range(d):
                        out_shift[count, a] = (choice[a, digit[a]] - 1) * periods[a]
                count += 1
            a = d - 1
            while a >= 0:
                digit[a] += 1
                if digit[a] < nchoice[a]:
                    break
                digit[a] = 0
                a -= 1
            if a < 0:
                break
    return count


def ghost_candidates(positions, box_lo, box_hi, cutoff, periodic_lengths=None, exclude_inside=True):
    """Particles and periodic images closer than ``cutoff`` to a box.

    The distance from a point to the box ``[box_lo, box_hi]`` is the norm of
    the per-axis excess ``max(lo - x, x - hi, 0)``; an image is selected when
    its squared distance is below ``cutoff**2``.

    Parameters
    ----------
    positions : array_like, shape (n, d)
        Particle positions; on periodic axes wrapped into one period window
        that also holds the box.
    box_lo, box_hi : array_like, shape (d,)
    cutoff : float
        Interaction cutoff (> 0; at most the period on periodic axes, since
        only shifts of one period are tried).
    periodic_lengths : array_like, shape (d,), optional
        Period L per axis, 0 for a non-periodic axis. Default None: none.
    exclude_inside : bool, optional
        Leave out the unshifted copy of a particle inside the closed box.
        Default True.

    Returns
    -------
    indices : ndarray of int64, shape (m,)
        Row of ``positions`` for each selected image; one particle may appear
        several times with different shifts.
    shifts : ndarray of float64, shape (m, d)
        Shift per image, each component in {-L, 0, +L}; the image is at
        ``positions[indices] + shifts``. Sorted by index, then shift.
    """
    x = np.ascontiguousarray(positions, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] not in (1, 2, 3):
        raise ValueError(f"positions must have shape (n, d) with d = 1, 2, 3, got {x.shape}")
    d = x.shape[1]
    lo = _vector(box_lo, d, "box_lo")
    hi = _vector(box_hi, d, "box_hi")
    periods = _periods(periodic_lengths, d, cutoff)
    cutoff2 = float(cutoff) ** 2
    empty_i = np.empty(0, dtype=np.int64)
    empty_s = np.empty((0, d))
    m = _scan_images(x, lo, hi, cutoff2, periods, bool(exclude_inside), empty_i, empty_s, False)
    indices = np.empty(m, dtype=np.int64)
    shifts = np.empty((m, d))
    _scan_images(x, lo, hi, cutoff2, periods, bool(exclude_inside), indices, shifts, True)
    return indices, shifts


@dataclass(frozen=True)
class GhostPlan:
    """What this rank sends to and receives from every rank.

    Attributes
    ----------
    send_indices : ndarray of int64, shape (m,)
        Local rows to send, grouped by destination rank in rank order.
    send_shifts : ndarray of float64, shape (m, d)
        Periodic shift of each sent row.
    send_counts, recv_counts : ndarray of int64, shape (nranks,)
        Rows sent to / received from each rank.
    """

    send_indices: np.ndarray
    send_shifts: np.ndarray
    send_counts: np.ndarray
    recv_counts: np.ndarray

    @property
    def send_displs(self) -> np.ndarray:
        """Offset of each destination's block in the send order."""
        return _displacements(self.send_counts)

    @property
    def recv_displs(self) -> np.ndarray:
        """Offset of each source's block in the received rows."""
        return _displacements(self.recv_counts)

    @property
    def n_recv(self) -> int:
        """Number of ghost rows this rank receives."""
        return int(self.recv_counts.sum())


def ghost_exchange_plan(comm, tree: OrbTree, positions, cutoff, periodic_lengths=None) -> GhostPlan:
    """Plan the ghost exchange of this rank's particles (collective).

    For every rank r, the local particles and images within ``cutoff`` of
    r's box are sent to r, except the unshifted local particles to this rank
    itself (they are not ghosts). Assumes the local particles are the ones
    this rank owns (call :func:`migrate` first).

    Parameters
    ----------
    comm : mpi4py communicator or None
        None for a run on one rank (``tree.nranks`` must be 1).
    tree : OrbTree
    positions : array_like, shape (n, d)
        This rank's particle positions.
    cutoff : float
    periodic_lengths : array_like, shape (d,), optional
        As in :func:`ghost_candidates`. Default None.

    Returns
    -------
    GhostPlan
    """
    rank, size = _rank_size(comm, tree)
    x = np.ascontiguousarray(positions, dtype=np.float64)
    d = tree.ndim
    if x.ndim != 2 or x.shape[1] != d:
        raise ValueError(f"positions must have shape (n, {d}), got {x.shape}")
    periods = _periods(periodic_lengths, d, cutoff)
    regions = owned_regions(tree, periods)
    indices, shifts = [], []
    counts = np.zeros(size, dtype=np.int64)
    for dest in _reachable_boxes(regions, x, float(cutoff), periods):
        idx, shift = ghost_candidates(x, regions[dest, 0], regions[dest, 1], cutoff,
                                      periods, exclude_inside=False)
        if dest == rank:
            keep = np.any(shift != 0.0, axis=1)
            idx, shift = idx[keep], shift[keep]
        indices.append(idx)
        shifts.append(shift)
        counts[dest] = idx.size
    send_indices = np.concatenate(indices) if indices else np.empty(0, dtype=np.int64)
    send_shifts = np.concatenate(shifts) if shifts else np.empty((0, d))
    if comm is None:
        recv_counts = counts.copy()
    else:
        recv_counts = np.empty(size, dtype=np.int64)
        comm.Alltoall(counts, recv_counts)
    return GhostPlan(send_indices, send_shifts, counts, recv_counts)


def exchange_arrays(comm, plan: GhostPlan, arrays, shifted=("positions",)):
    """Send the planned rows of each array; receive the ghosts (collective).

    Parameters
    ----------
    comm : mpi4py communicator or None
        None for a run on one rank: returns the local selection itself.
    plan : GhostPlan
        From :func:`ghost_exchange_plan`, built on the same local particles.
    arrays : dict of str to ndarray
        Per-particle arrays, each with the local particles along axis 0.
        Every rank must pass the same names with the same dtypes and shapes
        after axis 0.
    shifted : tuple of str, optional
        Names of the position-like arrays that get the periodic shift added.
        Default ``("positions",)``.

    Returns
    -------
    dict of str to ndarray
        Received rows of each array, concatenated in source-rank order (each
        source's rows sorted by its local index, then shift).
    """
    out = {}
    for name in sorted(arrays):  # same order on every rank: the collectives pair up
        rows = np.asarray(arrays[name])[plan.send_indices]
        if name in shifted:
            rows = rows + plan.send_shifts
        out[name] = _alltoallv(comm, np.ascontiguousarray(rows), plan.send_counts, plan.recv_counts)
    return {name: out[name] for name in arrays}


def migrate(comm, tree: OrbTree, arrays):
    """Send every particle to the rank owning its position (collective).

    Parameters
    ----------
    comm : mpi4py communicator or None
        None for a run on one rank (``tree.nranks`` must be 1).
    tree : OrbTree
    arrays : dict of str to ndarray
        Per-particle arrays of equal length, including ``"positions"``.
        If ``"ids"`` is present the new local particles are sorted by id
        (stable), which makes the local order independent of the layout.

    Returns
    -------
    dict of str to ndarray
        This rank's particles after migration, same names.
    """
    if "positions" not in arrays:
        raise ValueError("arrays must include 'positions'")
    n = len(arrays["positions"])
    for name, arr in arrays.items():
        if len(arr) != n:
            raise ValueError(f"array {name!r} has {len(arr)} rows, positions {n}")
    rank, size = _rank_size(comm, tree)
    dest = tree.owner(arrays["positions"])
    order = np.argsort(dest, kind="stable")
    send_counts = np.bincount(dest, minlength=size).astype(np.int64)
    if comm is None:
        recv_counts = send_counts.copy()
    else:
        recv_counts = np.empty(size, dtype=np.int64)
        comm.Alltoall(send_counts, recv_counts)
    out = {}
    for name in sorted(arrays):
        rows = np.ascontiguousarray(np.asarray(arrays[name])[order])
        out[name] = _alltoallv(comm, rows, send_counts, recv_counts)
    if "ids" in out:
        by_id = np.argsort(out["ids"], kind="stable")
        out = {name: arr[by_id] for name, arr in out.items()}
    return {name: out[name] for name in arrays}


# --------------------------------------------------------------------------
# internals


def _alltoallv(comm, rows, send_counts, recv_counts):
    """Exchange contiguous row blocks; rows are grouped by destination."""
    if comm is None:
        return rows.copy()
    tail = rows.shape[1:]
    per_row = int(np.prod(tail, dtype=np.int64))
    received = np.empty((int(recv_counts.sum()),) + tail, dtype=rows.dtype)
    send_n = send_counts * per_row
    recv_n = recv_counts * per_row
    comm.Alltoallv([rows, (send_n, _displacements(send_n))],
                   [received, (recv_n, _displacements(recv_n))])
    return received


def _displacements(counts):
    return np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)


def owned_regions(tree, periods) -> np.ndarray:
    """Each rank's box with its faces on the domain's non-periodic boundary opened to infinity.

    :meth:`OrbTree.owner` gives a particle outside the domain (gas that flew
    past the setup's bounding box) to the box it clamps onto, so what rank r
    owns is its box extended outwards across every face that lies on the
    domain's boundary.  Ghosts must be chosen by the distance to that region:
    by the distance to the closed box, two particles outside the domain on
    either side of a cut, closer than the cutoff, would not see each other.
    Periodic axes stay closed (their particles are wrapped into the domain).
    Shape (nranks, 2, d), like ``tree.boxes``.
    """
    regions = np.array(tree.boxes, dtype=np.float64)
    for a in range(tree.ndim):
        if periods[a] != 0.0:
            continue
        regions[regions[:, 0, a] == tree.domain_lo[a], 0, a] = -np.inf
        regions[regions[:, 1, a] == tree.domain_hi[a], 1, a] = np.inf
    return regions


def _reachable_boxes(regions, x, cutoff, periods):
    """Ranks whose region may be within cutoff of some local particle image."""
    nranks = regions.shape[0]
    if x.shape[0] == 0:
        return np.empty(0, dtype=np.int64)
    plo, phi = x.min(axis=0), x.max(axis=0)
    blo, bhi = regions[:, 0], regions[:, 1]
    gap2 = np.zeros(nranks)
    for a in range(regions.shape[2]):
        shifts = (0.0,) if periods[a] == 0.0 else (-periods[a], 0.0, periods[a])
        best = np.full(nranks, np.inf)
        for s in shifts:
            gap = np.maximum.reduce([blo[:, a] - (phi[a] + s), (plo[a] + s) - bhi[:, a],
                                     np.zeros(nranks)])
            best = np.minimum(best, gap * gap)
        gap2 += best
    return np.flatnonzero(gap2 < cutoff * cutoff)


def _rank_size(comm, tree):
    if comm is None:
        if tree.nranks != 1:
            raise ValueError(f"comm=None means one rank, but the tree has {tree.nranks} boxes")
        return 0, 1
    size = comm.Get_size()
    if tree.nranks != size:
        raise ValueError(f"tree has {tree.nranks} boxes, comm size is {size}")
    return comm.Get_rank(), size


def _vector(value, d, name):
    v = np.array(value, dtype=np.float64).reshape(-1)
    if v.size != d:
        raise ValueError(f"{name} must have length {d}, got {v.size}")
    return v


def _periods(periodic_lengths, d, cutoff):
    cutoff = float(cutoff)
    if not (np.isfinite(cutoff) and cutoff > 0.0):
        raise ValueError(f"cutoff must be finite and > 0, got {cutoff}")
    if periodic_lengths is None:
        return np.zeros(d)
    periods = _vector(periodic_lengths, d, "periodic_lengths")
    if np.any(periods < 0) or not np.all(np.isfinite(periods)):
        raise ValueError("periodic_lengths must be finite and >= 0")
    if np.any((periods > 0) & (periods < cutoff)):
        # Images beyond one period would be needed.
        raise ValueError("cutoff must not exceed a periodic length")
    return periods
