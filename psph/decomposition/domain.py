"""The MPI domain: ORB boxes, migration, the two ghost exchanges, reductions.

:class:`MPIDomain` has the interface of :class:`psph.decomposition.serial.SerialDomain`
(``wrap``, ``ghost_import``, ``ghost_update``, ``migrate``, ``sum``/``min``/
``max``, ``scatter_initial``, ``write_snapshot``), so the step loop runs
unchanged under ``mpirun -n P``.

Why the particle state is bitwise independent of P (docs/architecture.md section 4):

* a particle's sums run over the global cell grid in (cell, id) order, so they
  only need every particle within the cutoff to be present; the ghost import
  takes every particle and periodic image within ``cutoff * (1 + 1e-9)`` of the
  rank's box (the margin covers rounding in the loops' own cutoff test; extra
  ghosts add nothing to a sum);
* ghost positions are shifted with the same ``x + L`` the serial domain uses,
  and wrapping happens before migration, so every copy of a particle has the
  same bits on every rank count;
* ownership is ``OrbTree.owner(position)``: no particle lies on a cut, a point
  outside the domain goes to the nearest box, so the owner is deterministic;
* the time step is a global minimum (exact in any order).

Totals (energies, momenta) are ``Allreduce`` sums: they may differ in the last
bits between rank counts; the particles do not.

Every message is one mpi4py buffer collective on a packed byte matrix
(``Alltoall`` for counts, ``Alltoallv`` for rows): a row carries all fields of
one particle, so a migration or a ghost exchange is a single ``Alltoallv``.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

from psph.decomposition.ghosts import ghost_exchange_plan
from psph.decomposition.orb import OrbTree, load_imbalance, orb_decompose
from psph.boundaries.periodic import wrap_periodic
from psph.particles import ParticleStore

#: relative widening of the ghost cutoff (see the module docstring)
GHOST_MARGIN = 1e-9

#: initial layouts (tests and benchmarks): "orb" balanced boxes from the start;
#: "root": every particle starts on rank 0 and the first decomposition moves
#: them; "single": rank 0 owns everything for the whole run, the others are empty
LAYOUTS = ("orb", "root", "single")


def _cost(store) -> np.ndarray:
    """Each owned particle's work: neighbours + 1, times 2^level under block steps (a
    particle on level L is computed 2^L times a cycle: the ORB balances a whole cycle)."""
    cost = store["neighbours"].astype(np.float64) + 1.0 if store.has("neighbours") \
        else np.ones(store.n)
    if store.has("time_level"):
        cost = cost * np.ldexp(1.0, store["time_level"])
    return cost


class MPIDomain:
    """ORB-decomposed domain over an MPI communicator.

    Parameters
    ----------
    comm : mpi4py communicator
    box_lo, box_hi : (3,) arrays
        The global domain; on periodic axes the period is box_hi - box_lo.
    periodic : sequence of 3 bool
    dim : int
    rebalance_threshold : float, default 1.1
        A new ORB is made when max / mean of the per-rank cost (sum of
        neighbour counts + 1 of the owned particles, times 2^level with block time
        steps) exceeds this.
    layout : str, default "orb"
        One of :data:`LAYOUTS`.
    """

    def __init__(self, comm, box_lo, box_hi, periodic, dim, rebalance_threshold=1.1,
                 layout="orb"):
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        self.comm = comm
        self.rank = comm.Get_rank()
        self.nranks = comm.Get_size()
        self.dim = int(dim)
        self.box_lo = np.asarray(box_lo, dtype=float)
        self.box_hi = np.asarray(box_hi, dtype=float)
        self.periodic = np.asarray(periodic, dtype=bool)
        self.period = np.where(self.periodic, self.box_hi - self.box_lo, 0.0)
        self.rebalance_threshold = float(rebalance_threshold)
        self.layout = layout
        d = self.dim
        # ORB needs lo < hi on every axis it cuts; a 1D/2D box has zero
        # extent beyond dim, and the tree only sees the first dim axes.
        self._orb_lo = self.box_lo[:d].copy()
        self._orb_hi = np.maximum(self.box_hi[:d], self.box_lo[:d] + 1e-300)
        self.tree: OrbTree | None = None
        self._ghost_rows = None  # (send_indices, send_counts, recv_counts) of exchange 1
        self.rebalances = 0
        self.last_imbalance = 1.0
        #: the imbalance the last decomposition achieved: a new ORB is built when the
        #: imbalance exceeds rebalance_threshold times this (with a few particles per rank
        #: no cut gets below the threshold, and rebuilding every step gains nothing)
        self.achieved_imbalance = 1.0
        #: seconds in decomposition, migration and ghost exchanges (selection,
        #: packing and MPI calls), and in the MPI calls of those alone (benchmarks)
        self.comm_seconds = 0.0
        self.mpi_seconds = 0.0
        self.ghost_count = 0

    @classmethod
    def for_scene(cls, scene, comm, layout="orb"):
        """The domain of a scene's setup (every rank builds the same box)."""
        from psph.setups import build_initial_conditions

        ic = build_initial_conditions(scene)
        periodic = [a in scene.boundaries.periodic for a in ("x", "y", "z")]
        return cls(comm, ic.box_lo, ic.box_hi, periodic, scene.dim,
                   scene.parallel.rebalance_threshold, layout)

    # -- decomposition ------------------------------------------------------
    def decompose(self, positions, weights) -> None:
        """New ORB tree from this rank's positions and costs (collective)."""
        t0 = MPI.Wtime()
        d = self.dim
        if self.layout == "single":
            self.tree = _single_owner_tree(self._orb_lo, self._orb_hi, self.nranks)
        else:
            self.tree = orb_decompose(self.comm, positions[:, :d], weights, self._orb_lo,
                                      self._orb_hi)
        self.comm_seconds += MPI.Wtime() - t0

    def scatter_initial(self, ic) -> ParticleStore:
        """This rank's share of the global initial conditions (no gather on rank 0).

        Every rank holds the same deterministic global set; it offers an equal
        contiguous slice to the collective ORB and keeps what its box owns.
        """
        arrays = ic.arrays
        n = len(arrays["ids"])
        if self.layout == "orb":
            lo, hi = (n * self.rank) // self.nranks, (n * (self.rank + 1)) // self.nranks
            mine = slice(lo, hi)
        else:  # "root"/"single": rank 0 holds everything before the first decomposition
            mine = slice(0, n if self.rank == 0 else 0)
        share = {k: np.asarray(v)[mine] for k, v in arrays.items()}
        store = ParticleStore.from_arrays(share)
        self.decompose(store["position"], np.ones(store.n))
        self._send_to_owners(store)
        return store

    def distribute(self, store) -> ParticleStore:
        """Decompose an arbitrary starting layout (e.g. a checkpoint slice) and migrate."""
        self.decompose(store["position"], np.ones(store.n))
        self._send_to_owners(store)
        return store

    # -- the step loop's interface -----------------------------------------
    def wrap(self, pos: np.ndarray) -> None:
        """Put positions on periodic axes back into [lo, hi) (as the serial domain)."""
        wrap_periodic(pos, self.box_lo, self.period, self.periodic)

    def migrate(self, store) -> None:
        """Rebalance when the cost is too uneven, then send particles to their owners."""
        if self.tree is None:
            self.decompose(store["position"], np.ones(store.n))
        elif self.layout != "single":
            cost = _cost(store)
            self.last_imbalance = self._imbalance(cost)
            if self.last_imbalance > self.rebalance_threshold * self.achieved_imbalance:
                self.decompose(store["position"], cost)
                self.rebalances += 1
                self._send_to_owners(store)
                self.achieved_imbalance = self._imbalance(_cost(store))
                return
        self._send_to_owners(store)

    def _imbalance(self, cost) -> float:
        t0 = MPI.Wtime()
        out = load_imbalance(self.comm, float(cost.sum()))
        self.comm_seconds += MPI.Wtime() - t0
        return out

    def ghost_import(self, fields: dict, cutoff: float, send=None) -> dict:
        """Exchange 1: every particle and image within the cutoff of this rank's box.

        ``send``: a mask of the owned rows that may be sent (default all): the ghosts are
        those of all rows with the others left out, in the same order."""
        d = self.dim
        pos = fields["position"]
        t0 = MPI.Wtime()
        sub = None if send is None else np.flatnonzero(send)
        plan = ghost_exchange_plan(self.comm, self.tree,
                                   pos[:, :d] if sub is None else pos[sub, :d],
                                   cutoff * (1.0 + GHOST_MARGIN), self.period[:d])
        idx = plan.send_indices if sub is None else sub[plan.send_indices]
        self._ghost_rows = (idx, plan.send_counts, plan.recv_counts)
        rows = {k: np.asarray(v)[idx] for k, v in fields.items()}
        # the same x + L as SerialDomain.ghost_import: bitwise equal images
        rows["position"][:, :d] += plan.send_shifts
        out = self._exchange(rows, plan.send_counts, plan.recv_counts)
        self.comm_seconds += MPI.Wtime() - t0
        self.ghost_count = len(out["position"])
        return out

    def ghost_update(self, fields: dict) -> dict:
        """Exchange 2: density-pass results for the ghosts of exchange 1."""
        idx, send, recv = self._ghost_rows
        t0 = MPI.Wtime()
        out = self._exchange({k: np.asarray(v)[idx] for k, v in fields.items()}, send, recv)
        self.comm_seconds += MPI.Wtime() - t0
        return out

    def owns(self, points: np.ndarray) -> np.ndarray:
        """Which of these points (e.g. injector positions) this rank's box owns."""
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        return self.tree.owner(np.asarray(points)[:, : self.dim]) == self.rank

    def min_each(self, x) -> np.ndarray:
        """Element-wise global minimum of an array (one Allreduce)."""
        a = np.ascontiguousarray(x, dtype=float)
        out = np.empty_like(a)
        self.comm.Allreduce(a, out, op=MPI.MIN)
        return out

    def sum(self, x):
        a = np.ascontiguousarray(x, dtype=float)
        out = np.empty_like(a)
        t0 = MPI.Wtime()
        self.comm.Allreduce(a, out, op=MPI.SUM)
        self.mpi_seconds += MPI.Wtime() - t0
        return out

    def min(self, x: float) -> float:
        out = np.empty(1)
        t0 = MPI.Wtime()
        self.comm.Allreduce(np.array([float(x)]), out, op=MPI.MIN)
        self.mpi_seconds += MPI.Wtime() - t0
        return float(out[0])

    def max(self, x: float) -> float:
        out = np.empty(1)
        self.comm.Allreduce(np.array([float(x)]), out, op=MPI.MAX)
        return float(out[0])

    def write_snapshot(self, path, store, header) -> None:
        """One HDF5 file for all ranks (:mod:`psph.io.parallel`)."""
        from psph.io.parallel import write_snapshot_parallel
        from psph.io.snapshot import snapshot_arrays

        write_snapshot_parallel(self.comm, path, snapshot_arrays(store), **header)

    # -- internals -------------------------------------------------------------
    def _send_to_owners(self, store) -> None:
        """Migration: one Alltoallv of packed rows; the new local set sorted by id."""
        t0 = MPI.Wtime()
        dest = self.tree.owner(store["position"][:, : self.dim])
        send = np.bincount(dest, minlength=self.nranks).astype(np.int64)
        recv = np.empty(self.nranks, dtype=np.int64)
        self.comm.Alltoall(send, recv)
        moved = np.array([int(send[self.rank] != store.n or recv[self.rank] != recv.sum())])
        any_moved = np.empty(1, dtype=moved.dtype)
        self.comm.Allreduce(moved, any_moved, op=MPI.MAX)
        if not any_moved[0]:  # nothing moves anywhere: keep the (id-sorted) order
            self.comm_seconds += MPI.Wtime() - t0
            return
        order = np.argsort(dest, kind="stable")
        out = self._exchange(store.take(order), send, recv)
        by_id = np.argsort(out["ids"], kind="stable")
        store.replace({k: v[by_id] for k, v in out.items()})
        self.comm_seconds += MPI.Wtime() - t0

    def _exchange(self, rows: dict, send_counts, recv_counts) -> dict:
        """Alltoallv of per-particle rows of several fields, packed into one byte matrix."""
        names = sorted(rows)  # same order on every rank
        n = len(rows[names[0]])
        layout = []
        cols = []
        for k in names:
            a = np.ascontiguousarray(rows[k])
            tail = a.shape[1:]
            width = a.dtype.itemsize * int(np.prod(tail, dtype=np.int64))
            b = a.reshape(n, width // a.dtype.itemsize).view(np.uint8) if n else \
                np.zeros((0, width), np.uint8)
            layout.append((k, a.dtype, tail, width))
            cols.append(b)
        width = sum(w for *_, w in layout)
        packed = np.ascontiguousarray(np.concatenate(cols, axis=1)) if n else \
            np.zeros((0, width), np.uint8)
        m = int(recv_counts.sum())
        recv = np.empty((m, width), dtype=np.uint8)
        sn = np.asarray(send_counts, dtype=np.int64) * width
        rn = np.asarray(recv_counts, dtype=np.int64) * width
        t0 = MPI.Wtime()
        self.comm.Alltoallv([packed, (sn, _displs(sn)), MPI.BYTE],
                            [recv, (rn, _displs(rn)), MPI.BYTE])
        self.mpi_seconds += MPI.Wtime() - t0
        out = {}
        c = 0
        for k, dtype, tail, w in layout:
            block = np.ascontiguousarray(recv[:, c:c + w])
            out[k] = block.view(dtype).reshape((m,) + tail)
            c += w
        return {k: out[k] for k in rows}


def _displs(counts):
    return np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)



def _single_owner_tree(lo, hi, nranks) -> OrbTree:
    """A tree whose rank 0 owns the whole domain and every other rank nothing.

    Every cut sits one ulp above the domain's upper face, so every (clamped)
    point goes left, down to rank 0. The empty ranks' boxes are flat slabs
    beyond the face: they receive a few harmless ghosts and own nothing.
    """
    shape = orb_decompose(None, np.zeros((0, lo.size)), np.zeros(0), lo, hi, nranks)
    cut = np.nextafter(hi[shape.node_axis], np.inf)
    boxes = np.empty((nranks, 2, lo.size))
    boxes[:, 0], boxes[:, 1] = lo, hi
    for r0, r1, ax, c in zip(shape.node_r0, shape.node_r1, shape.node_axis, cut):
        mid = r0 + (r1 - r0) // 2
        boxes[r0:mid, 1, ax] = c
        boxes[mid:r1, 0, ax] = c
    return OrbTree(boxes=boxes, domain_lo=shape.domain_lo, domain_hi=shape.domain_hi,
                   node_r0=shape.node_r0, node_r1=shape.node_r1, node_axis=shape.node_axis,
                   node_cut=cut)
