"""Snapshot and checkpoint write/read throughput (MB/s) at 1e6 particles.

    .venv/bin/python benchmarks/io.py                      # 1 rank
    mpirun -n 2 .venv/bin/python benchmarks/io.py          # 2 ranks: collective and fallback
    .venv/bin/python benchmarks/io.py --n 100000 --dir /tmp

The particle data are random (I/O does not care); every rank holds n/P rows.
The checkpoint write includes the fsync, the rename and the SHA-256 sidecar;
the checkpoint read includes the checksum verification.  Results are printed
and appended to benchmarks/results/io.csv (one line per measurement).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from psph.io.checkpoint import read_checkpoint, write_checkpoint  # noqa: E402
from psph.io.snapshot import read_snapshot, snapshot_arrays, write_snapshot_serial  # noqa: E402
from psph.particles import BASE_FIELDS, ParticleStore  # noqa: E402
from psph.scene import resolve  # noqa: E402

SCENE = {"scene": {"name": "io", "dimension": 3, "end_time": 1.0},
         "kernel": {"h": 0.01}, "setup": {"kind": "lattice", "n_per_axis": 100}}


class _Sim:
    """What the writers read from a simulation, without the physics."""

    def __init__(self, store, domain, scene):
        self.store, self.domain, self.scene = store, domain, scene
        self.time, self.dt, self.step_count, self.dim = 0.5, 1e-3, 100, 3
        self.wall_impulse = np.zeros(3)
        self.box_lo, self.box_hi = np.zeros(3), np.ones(3)
        self.counters = {}


class _Comm:
    def __init__(self, comm):
        self.comm, self.rank = comm, (comm.Get_rank() if comm else 0)


def make_store(n, rank, size, seed=1):
    lo, hi = n * rank // size, n * (rank + 1) // size
    rng = np.random.default_rng(seed + rank)
    s = ParticleStore(hi - lo, BASE_FIELDS)
    for k in BASE_FIELDS:
        a = s[k]
        if k == "ids":
            s[k] = np.arange(lo, hi)
        elif a.dtype == np.float64:
            s[k] = rng.random(a.shape)
        elif a.dtype == np.int64:
            s[k] = rng.integers(0, 100, a.shape)
    return s


def timed(comm, fn):
    if comm:
        comm.Barrier()
    t0 = time.perf_counter()
    fn()
    if comm:
        comm.Barrier()
    return time.perf_counter() - t0


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=1_000_000)
    p.add_argument("--dir", default="benchmarks/results/io_tmp")
    p.add_argument("--out", default="benchmarks/results/io.csv")
    args = p.parse_args()
    comm = None
    try:
        from mpi4py import MPI
        if MPI.COMM_WORLD.Get_size() > 1:
            comm = MPI.COMM_WORLD
    except ImportError:
        pass
    rank, size = (comm.Get_rank(), comm.Get_size()) if comm else (0, 1)
    d = args.dir
    if rank == 0:
        os.makedirs(d, exist_ok=True)
    if comm:
        comm.Barrier()
    scene = resolve(SCENE, "benchmark")
    store = make_store(args.n, rank, size)
    sim = _Sim(store, _Comm(comm), scene)
    header = dict(time=0.5, step=100, dimension=3, box_size=np.ones(3), scene_text="")
    snap, ck = os.path.join(d, "snapshot.h5"), os.path.join(d, "checkpoint.h5")
    methods = ["serial"] if comm is None else ["mpio", "turns"]
    rows = []
    for method in methods:
        if method == "serial":
            write = lambda: write_snapshot_serial(snap, snapshot_arrays(store), **header)  # noqa
        else:
            from psph.io.parallel import write_snapshot_parallel
            write = lambda: write_snapshot_parallel(comm, snap, snapshot_arrays(store),  # noqa
                                                    method=method, **header)
        for what, fn, path in (
                ("snapshot write", write, snap),
                ("snapshot read", lambda: read_snapshot(snap), snap),
                ("checkpoint write", lambda: write_checkpoint(
                    ck, sim, method="auto" if method == "serial" else method), ck),
                ("checkpoint read", lambda: read_checkpoint(
                    ck, rows=slice(args.n * rank // size, args.n * (rank + 1) // size)), ck)):
            if "read" in what and what.startswith("snapshot") and size > 1:
                fn = (lambda: read_snapshot(snap)) if rank == 0 else (lambda: None)
                what += " (rank 0, whole file)"
            best = min(timed(comm, fn) for _ in range(2))
            mb = os.path.getsize(path) / 1e6
            rows.append((what, method, size, args.n, mb, best, mb / best))
    if rank == 0:
        new = not os.path.exists(args.out)
        with open(args.out, "a") as f:
            if new:
                f.write("operation,method,ranks,particles,MB,seconds,MB_per_s\n")
            for r in rows:
                f.write(",".join(map(str, r)) + "\n")
        print(f"{'operation':38s} {'method':7s} ranks {'MB':>8s} {'s':>7s} {'MB/s':>8s}")
        for what, m, sz, n, mb, s, rate in rows:
            print(f"{what:38s} {m:7s} {sz:5d} {mb:8.1f} {s:7.3f} {rate:8.0f}")
        for f in (snap, ck, ck + ".sha256"):
            if os.path.exists(f):
                os.remove(f)


if __name__ == "__main__":
    main()
