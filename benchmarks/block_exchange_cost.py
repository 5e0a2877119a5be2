"""What the MPI exchanges of a block-step substep cost, per rank, from one disc checkpoint.

    mpirun -n 2 python benchmarks/block_exchange_cost.py runs/disc_viscous_h5e-3 \\
        [--substeps 256] [--warm 64]

Loads the run's newest valid checkpoint on every rank (block steps on; rank 0 offers
the particles, the ORB spreads them), takes ``--warm`` substeps, then times
``--substeps`` more and prints per rank: the wall and CPU time per substep, the
domain's time in decomposition, migration and ghost exchanges (``comm``: selection,
packing and MPI calls) and in the MPI calls alone (``mpi``: mostly waiting for the other
ranks), the ghosts imported per force evaluation, and how many of them lie within the
cutoff of a particle whose forces are computed (what an exchange of only what the
active particles need would send, before the limiter's and the lonely particles'
checks, which need more).  Then it times, alone, the packing and the ``Alltoallv`` of one
exchange of the fields of ghost exchange 1 for as many rows as were imported and for as
many as were within the cutoff (the fastest of ``--repeat`` calls, to leave out the
waits for the other rank): what sending only the needed rows would save per exchange.
"""
from __future__ import annotations

import argparse
import time
import tomllib

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from psph.decomposition.domain import MPIDomain
from psph.io.checkpoint import newest_valid_checkpoint, read_checkpoint
from psph.particles import ParticleStore
from psph.scene import resolve
from psph.simulation import Simulation

KEEP = ("position", "velocity", "mass", "internal_energy", "smoothing_length", "ids", "fixed",
        "acceleration", "du_dt")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--substeps", type=int, default=256)
    ap.add_argument("--warm", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=300)
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    ck = read_checkpoint(newest_valid_checkpoint(args.run))
    raw = tomllib.loads(ck.scene_text)
    raw.setdefault("time", {})["block_steps"] = True
    scene = resolve(raw, f"{ck.path} [scene]")
    arrays = ck.arrays
    by_id = np.argsort(arrays["ids"], kind="stable")
    arrays = {k: v[by_id] if comm.rank == 0 else v[:0] for k, v in arrays.items() if k in KEEP}
    periodic = [a in scene.boundaries.periodic for a in ("x", "y", "z")]
    dom = MPIDomain(comm, ck.box_lo, ck.box_hi, periodic, scene.dim,
                    scene.parallel.rebalance_threshold)
    sim = Simulation(scene, domain=dom, store=ParticleStore.from_arrays(arrays), time=ck.time,
                     step=ck.step, box=(ck.box_lo, ck.box_hi))
    sim.counters.update({k: v for k, v in ck.counters.items() if not k.startswith("block_")})
    for _ in range(args.warm):
        sim.step()
    needed = [0, 0]
    limits = sim._block_limits

    def counting(ctx, srt):
        # ghosts within the cutoff of a computed particle (a measurement only)
        limits(ctx, srt)
        ghost = ctx.order >= sim.store.n
        if ghost.any() and ctx.targets.size:
            d, _ = cKDTree(srt["position"][ctx.targets]).query(
                srt["position"][ghost], distance_upper_bound=sim.cutoff)
            needed[0] += int(np.isfinite(d).sum())
        needed[1] += int(ghost.sum())

    sim._block_limits = counting
    dom.comm_seconds = dom.mpi_seconds = 0.0
    comm.Barrier()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(args.substeps):
        sim.step()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = args.substeps
    line = (f"rank {comm.rank}/{comm.size}: {sim.store.n} particles; per substep wall "
            f"{1e3 * wall / n:.2f} ms, CPU {1e3 * cpu / n:.2f} ms, comm "
            f"{1e3 * dom.comm_seconds / n:.2f} ms (of which MPI calls "
            f"{1e3 * dom.mpi_seconds / n:.2f} ms); ghosts per force evaluation "
            f"{needed[1] / n:.0f}, within the cutoff of a computed particle "
            f"{needed[0] / n:.0f} ({needed[0] / max(needed[1], 1):.0%})")
    # the volume alone: one exchange of the fields of exchange 1, all rows / needed rows
    s = sim.store
    fields = {"position": s["position"], "velocity": s["velocity"], "mass": s["mass"],
              "smoothing_length": s["smoothing_length"], "ids": s["ids"],
              "time_level": s["time_level"], "tick_start": s["tick_start"]}
    best = {}
    for label, rows in (("all", needed[1] / n), ("needed", needed[0] / n)):
        k = min(int(round(rows)), s.n)
        send = np.zeros(comm.size, dtype=np.int64)
        send[(comm.rank + 1) % comm.size] = k
        recv = np.empty_like(send)
        comm.Alltoall(send, recv)
        idx = np.arange(k)
        times = []
        for _ in range(args.repeat):
            comm.Barrier()
            t = time.perf_counter()
            dom._exchange({f: v[idx] for f, v in fields.items()}, send, recv)
            times.append(time.perf_counter() - t)
        best[label] = (k, min(times))
    line += ("; one exchange of " + ", ".join(f"{k} rows {1e6 * t:.0f} us"
                                              for k, t in best.values()))
    lines = comm.gather(line)
    if comm.rank == 0:
        print("\n".join(lines), flush=True)


if __name__ == "__main__":
    main()
