"""CPU time of one block-step substep, from one disc checkpoint (serial).

    python benchmarks/block_substep_cost.py runs/disc_viscous_h5e-3 [--substeps 512]
        [--warm 64] [--profile 25] [--save state.npz]

Loads the run's newest valid checkpoint as benchmarks/block_speedup.py does (block
steps on, forces recomputed), takes ``--warm`` substeps, then times ``--substeps``
more in process CPU time (the machine may be shared: CPU time is less sensitive to
the load than wall time).  ``--profile N`` runs the timed substeps under cProfile
and prints its N largest entries by own time (the profile's overhead inflates the
figure it prints beside them).  ``--save`` writes the end state (every per-particle
field, sorted by id) to an ``.npz`` file, so that two versions of the code can be
compared bit for bit; run it from each version's tree with PYTHONPATH=. to compare.
"""
from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from block_speedup import start  # noqa: E402

from psph.io.checkpoint import newest_valid_checkpoint, read_checkpoint  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--substeps", type=int, default=512)
    ap.add_argument("--warm", type=int, default=64)
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    ap.add_argument("--save")
    args = ap.parse_args(argv)
    ck = read_checkpoint(newest_valid_checkpoint(args.run))
    sim = start(ck, True)
    for _ in range(args.warm):
        sim.step()
    active0 = int(sim.counters.get("block_active", 0))
    prof = cProfile.Profile() if args.profile else None
    t0 = time.process_time()
    if prof:
        prof.enable()
    for _ in range(args.substeps):
        sim.step()
    if prof:
        prof.disable()
    cpu = time.process_time() - t0
    active = (int(sim.counters["block_active"]) - active0) / args.substeps
    print(f"{os.getcwd()}: {args.substeps} substeps, N = {sim.store.n}, {active:.1f} active "
          f"per substep: CPU {1e3 * cpu / args.substeps:.3f} ms per substep"
          + (" (under cProfile)" if prof else ""), flush=True)
    if prof:
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.profile)
    if args.save:
        s = sim.store
        by_id = np.argsort(s["ids"], kind="stable")
        np.savez(args.save, time=sim.time, **{f: s[f][by_id] for f in s.field_names})
    return cpu / args.substeps


if __name__ == "__main__":
    main()
