"""Strong and weak scaling of the MPI domain on a 3D periodic box.

The problem: a jittered cubic lattice of gas with a bulk velocity, periodic on
every axis, GASPHER with l = 3 and h = 1.3 lattice spacings (about 280
neighbours inside the cutoff), the same step loop as ``psph run``.

Strong scaling: 60^3 = 216 000 particles on 1, 2 and 4 ranks.  Weak scaling:
about 1e5 particles per rank (46^3 on 1, 58^3 on 2, 73^3 on 4 ranks).  The
machine this was written on has 2 cores: the 4-rank runs are oversubscribed
(two ranks per core) and labelled so; their efficiency measures
oversubscription, not the code.

Per run: time per step (max over ranks of the mean over the timed steps),
the share of the step spent in decomposition + migration + ghost exchange
(selection, packing and MPI calls) and in the MPI calls alone, ghosts per
rank, and the parallel efficiency T1 / (P TP) (strong) or T1 / TP (weak).

Usage::

    python benchmarks/scaling.py                 # all runs, writes benchmarks/results/
    python benchmarks/scaling.py --quick         # small sizes, a smoke test
    mpirun -n 2 python benchmarks/scaling.py --one 60 --steps 5   # one measurement (JSON line)
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scene_for(n_per_axis: int):
    from psph.scene import resolve

    return resolve({
        "scene": {"name": "scaling", "dimension": 3, "end_time": 1e9},
        "kernel": {"type": "gasper", "h": 1.3 / n_per_axis, "cutoff": 3.0,
                   "self_term": "exclude"},
        "boundaries": {"periodic": ["x", "y", "z"]},
        "setup": {"kind": "lattice", "n_per_axis": n_per_axis, "jitter": 0.2,
                  "velocity": [0.5, 0.3, 0.1]},
    }, "benchmarks/scaling.py")


def measure(n_per_axis: int, steps: int) -> dict | None:
    """One measurement on the current MPI world; the record on rank 0, None elsewhere."""
    from mpi4py import MPI

    from psph.simulation import Simulation

    comm = MPI.COMM_WORLD
    scene = scene_for(n_per_axis)
    domain = None
    if comm.size > 1:
        from psph.decomposition.domain import MPIDomain
        domain = MPIDomain.for_scene(scene, comm)
    sim = Simulation(scene, domain=domain)
    sim.step()  # warm-up (compilation cache, first migration)
    d = sim.domain
    c0, m0 = getattr(d, "comm_seconds", 0.0), getattr(d, "mpi_seconds", 0.0)
    comm.Barrier()
    t0, p0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
    elapsed = time.perf_counter() - t0
    cpu = time.process_time() - p0
    comm_s = getattr(d, "comm_seconds", 0.0) - c0
    mpi_s = getattr(d, "mpi_seconds", 0.0) - m0
    ghosts = getattr(d, "ghost_count", None)
    if ghosts is None:  # the serial domain: periodic images only
        ghosts = int(d._src.size)
    per_rank = comm.gather((elapsed, comm_s, mpi_s, ghosts, sim.store.n, cpu), root=0)
    if comm.rank:
        return None
    el, cs, ms, gh, n, cp = (np.array(v, dtype=float) for v in zip(*per_rank))
    return {
        "ranks": comm.size,
        "particles": int(n.sum()),
        "particles_per_rank_max": int(n.max()),
        "steps": steps,
        "seconds_per_step": float(el.max() / steps),
        # CPU seconds per step of the busiest rank: with other jobs on the
        # machine the wall time also counts the time the rank was not running
        "cpu_seconds_per_step": float(cp.max() / steps),
        "exchange_share": float(np.mean(cs / el)),
        "mpi_share": float(np.mean(ms / el)),
        "ghosts_per_rank_mean": float(gh.mean()),
        "ghosts_per_rank_max": int(gh.max()),
        "rebalances": int(getattr(d, "rebalances", 0)),
        "cores": os.cpu_count(),
    }


def launch(nranks: int, n_per_axis: int, steps: int) -> dict:
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = [sys.executable, os.path.abspath(__file__), "--one", str(n_per_axis),
           "--steps", str(steps)]
    if nranks > 1:
        cmd = [shutil.which("mpirun"), "-n", str(nranks), "--oversubscribe"] + cmd
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    if out.returncode:
        raise RuntimeError(out.stderr[-3000:])
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    rec["oversubscribed"] = nranks > (os.cpu_count() or 1)
    return rec


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--one", type=int, metavar="N", help="one measurement, N^3 particles")
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--ranks", default="1,2,4")
    p.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "results"))
    a = p.parse_args(argv)
    if a.one:
        rec = measure(a.one, a.steps)
        if rec is not None:
            print(json.dumps(rec))
        return 0
    ranks = [int(r) for r in a.ranks.split(",")]
    strong_n = 24 if a.quick else 60
    weak_n = {1: 20, 2: 25, 4: 32} if a.quick else {1: 46, 2: 58, 4: 73}
    results = {"strong": [], "weak": []}
    for r in ranks:
        rec = launch(r, strong_n, a.steps)
        results["strong"].append(rec)
        print("strong", json.dumps(rec), flush=True)
    for r in ranks:
        if r in weak_n:
            rec = launch(r, weak_n[r], a.steps) if not (r == 1 and weak_n[r] == strong_n) else \
                results["strong"][0]
            results["weak"].append(rec)
            print("weak", json.dumps(rec), flush=True)
    t1 = results["strong"][0]["seconds_per_step"]
    for rec in results["strong"]:
        rec["efficiency"] = t1 / (rec["ranks"] * rec["seconds_per_step"])
        rec["cpu_efficiency"] = (results["strong"][0]["cpu_seconds_per_step"]
                                 / (rec["ranks"] * rec["cpu_seconds_per_step"]))
    w1 = results["weak"][0]["seconds_per_step"] / results["weak"][0]["particles"]
    for rec in results["weak"]:
        # per-particle cost on 1 rank over per-particle-per-rank cost on P ranks
        rec["efficiency"] = w1 * rec["particles"] / rec["ranks"] / rec["seconds_per_step"]
        c1 = results["weak"][0]["cpu_seconds_per_step"] / results["weak"][0]["particles"]
        rec["cpu_efficiency"] = c1 * rec["particles"] / rec["ranks"] / rec["cpu_seconds_per_step"]
    os.makedirs(a.out, exist_ok=True)
    stem = "scaling_quick" if a.quick else "scaling"
    with open(os.path.join(a.out, stem + ".json"), "w") as f:
        json.dump(results, f, indent=1)
    table = _table(results)
    with open(os.path.join(a.out, stem + ".md"), "w") as f:
        f.write(table)
    print(table)
    _plot(results, os.path.join(a.out, stem + ".png"))
    return 0


def _table(results) -> str:
    rows = ["| run | ranks | particles | s/step (wall) | efficiency (wall) | CPU s/step "
            "(busiest rank) | efficiency (CPU) | exchange share | MPI share "
            "| ghosts/rank (mean, max) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for kind in ("strong", "weak"):
        for r in results[kind]:
            label = f"{r['ranks']}" + (" (oversubscribed, 2 cores)" if r["oversubscribed"] else "")
            rows.append(f"| {kind} | {label} | {r['particles']} | {r['seconds_per_step']:.3f} | "
                        f"{r['efficiency']:.2f} | {r['cpu_seconds_per_step']:.3f} | "
                        f"{r['cpu_efficiency']:.2f} | {100 * r['exchange_share']:.1f} % | "
                        f"{100 * r['mpi_share']:.1f} % | {r['ghosts_per_rank_mean']:.0f}, "
                        f"{r['ghosts_per_rank_max']} |")
    return "\n".join(rows) + "\n"


def _plot(results, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for kind, marker in (("strong", "o"), ("weak", "s")):
        r = results[kind]
        p = [x["ranks"] for x in r]
        ax[0].plot(p, [x["seconds_per_step"] for x in r], marker=marker, label=kind)
        line, = ax[1].plot(p, [x["efficiency"] for x in r], marker=marker, label=f"{kind} (wall)")
        ax[1].plot(p, [x["cpu_efficiency"] for x in r], marker=marker, ls=":",
                   color=line.get_color(), label=f"{kind} (CPU time)")
    ax[0].set(xlabel="ranks", ylabel="seconds per step", xticks=[1, 2, 4])
    ax[1].set(xlabel="ranks (4: oversubscribed on 2 cores)", ylabel="parallel efficiency",
              xticks=[1, 2, 4], ylim=(0, 1.2))
    ax[1].axhline(0.9, color="grey", lw=0.8, ls="--")
    for a in ax:
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
