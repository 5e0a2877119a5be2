"""Per-particle time-step limits in a disc: what individual (block) time steps would gain.

    python benchmarks/disc_timesteps.py runs/disc_viscous_quick [more run dirs ...]

Loads each run's newest valid checkpoint, evaluates the forces once, and for
every particle takes dt_i = min(Courant, force, energy, viscous) of its own.
It prints and writes (benchmarks/results/disc_timesteps_<run>.{json,png}) the
histogram of log2(dt_i / dt) against the global dt = min_i dt_i, the criterion
that sets each particle's limit, and the work a power-of-two block scheme
would do: sum_i dt / dt_level_i against N (dt_level_i = dt 2^floor(log2(dt_i/dt)),
capped at 2^MAX_LEVEL), i.e. the ideal speed-up of the force evaluations.
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from psph.io.checkpoint import newest_valid_checkpoint, read_checkpoint
from psph.particles import ParticleStore
from psph.simulation import Simulation

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
MAX_LEVEL = 12


def limits_of_run(run_dir):
    path = newest_valid_checkpoint(run_dir)
    ck = read_checkpoint(path)
    arrays = ck.arrays
    by_id = np.argsort(arrays["ids"], kind="stable")
    arrays = {k: v[by_id] for k, v in arrays.items()}
    sim = Simulation(ck.scene(), store=ParticleStore.from_arrays(arrays, tuple(arrays)),
                     time=ck.time, step=ck.step, dt=ck.dt, box=(ck.box_lo, ck.box_hi),
                     restored=True)
    sim.compute_forces()
    return path, sim, sim.timestep_limits()


def summarise(run_dir):
    path, sim, lim = limits_of_run(run_dir)
    names = sorted(lim)
    table = np.vstack([lim[k] for k in names])
    dt_i = table.min(axis=0)
    which = np.array(names)[table.argmin(axis=0)]
    dt = float(dt_i.min())
    level = np.minimum(np.floor(np.log2(dt_i / dt)).astype(int), MAX_LEVEL)
    counts = np.bincount(level, minlength=MAX_LEVEL + 1)
    work = float(np.sum(2.0 ** -level))
    out = {
        "run": run_dir, "checkpoint": path, "time": sim.time, "step": sim.step_count,
        "n": int(sim.store.n), "dt_global": dt,
        "level_counts": counts.tolist(),
        "set_by": {k: int(np.sum(which == k)) for k in names},
        "median_dt_ratio": float(np.median(dt_i / dt)),
        "block_work_fraction": work / len(dt_i),
        "ideal_speedup": len(dt_i) / work,
    }
    return out, dt_i / dt, which


def main(argv):
    os.makedirs(RESULTS, exist_ok=True)
    for run_dir in argv:
        res, ratio, which = summarise(run_dir)
        tag = os.path.basename(os.path.normpath(run_dir))
        print(f"{run_dir}: t = {res['time']:.4g}, N = {res['n']}, global dt = "
              f"{res['dt_global']:.3g}; median dt_i / dt = {res['median_dt_ratio']:.3g}; "
              f"set by {res['set_by']}")
        print("  level (dt 2^k):  " + " ".join(f"{k}:{c}" for k, c in
                                               enumerate(res["level_counts"]) if c))
        print(f"  block steps would do {res['block_work_fraction']:.3f} of the force "
              f"evaluations (ideal speed-up {res['ideal_speedup']:.2f})")
        with open(os.path.join(RESULTS, f"disc_timesteps_{tag}.json"), "w") as f:
            json.dump(res, f, indent=1)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4))
        bins = np.arange(0, MAX_LEVEL + 2)
        for k in sorted(set(which)):
            ax.hist(np.log2(ratio[which == k]), bins=bins, histtype="step", label=f"set by {k}")
        ax.hist(np.log2(ratio), bins=bins, histtype="step", color="k", label="all")
        ax.set_xlabel("log2(dt_i / global dt)")
        ax.set_ylabel("particles")
        ax.set_title(f"{tag}: t = {res['time']:.3g}, N = {res['n']}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(RESULTS, f"disc_timesteps_{tag}.png"), dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main(sys.argv[1:] or ["runs/disc_viscous_quick"])
