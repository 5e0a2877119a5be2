"""Block time steps against one global step, side by side from one disc checkpoint.

    python benchmarks/block_speedup.py runs/disc_viscous_h5e-3 [--span 2e-3] [--repeat 1]
    python benchmarks/block_speedup.py RUN --checkpoint PATH --span 0.01 \
        --modes global,block,block@0.5,block@0.5:orbital

A mode is ``global`` or ``block``, optionally ``@S`` (every time-step coefficient of
``[time]``, courant, force, viscous, energy and orbital, times S) and ``:KEY,KEY``
(only those coefficients scaled).  Each mode also reports the open system's energy
budget change over the span, (E + E_accreted + E_ejected - E_injected) at the end
minus at the start, absolute and over |E|: the monitor's unexplained energy error.

Loads the run's newest valid checkpoint, and for each mode (global step, block
steps) starts a fresh simulation from it (forces recomputed, so both start
from the same state) on one rank, advances it by ``--span`` of simulated time,
and reports the wall and CPU time, the steps (substeps) taken, the force evaluations
per particle (active particle updates / N), the energy change of the gas
present, and the level histogram at the end.  Figures are printed and written
to ``benchmarks/results/block_speedup_<run>.json``; the ratio of the two
wall times is the speed-up.  Runs the modes alternately ``--repeat`` times and
reports medians (the machine may be shared).  ``--save PREFIX`` writes each mode's end
state of the last repeat (every per-particle field, sorted by id) to
``PREFIX_global.npz`` and ``PREFIX_block.npz``, for bitwise comparisons between two
versions of the code (run the script from each version's tree with PYTHONPATH=.).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tomllib

import numpy as np

from psph.io.checkpoint import newest_valid_checkpoint, read_checkpoint
from psph.particles import ParticleStore
from psph.scene import resolve
from psph.simulation import Simulation

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


#: the [time] coefficients a mode's @S scales
COEFFICIENTS = ("courant", "force", "viscous", "energy", "orbital")


def parse_mode(text: str):
    """'block@0.5:orbital' -> (True, 0.5, ('orbital',)); refuses anything else."""
    name, _, rest = text.partition("@")
    scale, _, keys = rest.partition(":")
    if name not in ("global", "block"):
        raise SystemExit(f"block_speedup: mode {text!r}: must start with 'global' or 'block'")
    try:
        factor = float(scale) if scale else 1.0
    except ValueError:
        factor = float("nan")
    if not factor > 0:
        raise SystemExit(f"block_speedup: mode {text!r}: the scale after @ must be a "
                         "positive number")
    only = tuple(k for k in keys.split(",") if k) or COEFFICIENTS
    bad = [k for k in only if k not in COEFFICIENTS]
    if bad:
        raise SystemExit(f"block_speedup: mode {text!r}: unknown coefficient {bad[0]!r}; "
                         f"accepted: {', '.join(COEFFICIENTS)}")
    return name == "block", factor, only


def start(ck, block: bool, scale: float = 1.0, only=COEFFICIENTS):
    raw = tomllib.loads(ck.scene_text)
    raw.setdefault("time", {})["block_steps"] = block
    if scale != 1.0:
        t = resolve(tomllib.loads(ck.scene_text), f"{ck.path} [scene]").time
        for key in only:
            raw["time"][key] = getattr(t, key) * scale
    scene = resolve(raw, f"{ck.path} [scene]")
    arrays = ck.arrays
    by_id = np.argsort(arrays["ids"], kind="stable")
    arrays = {k: v[by_id] for k, v in arrays.items() if k in
              ("position", "velocity", "mass", "internal_energy", "smoothing_length", "ids",
               "fixed", "acceleration", "du_dt")}
    sim = Simulation(scene, store=ParticleStore.from_arrays(arrays),
                     time=ck.time, step=ck.step, box=(ck.box_lo, ck.box_hi))
    sim.counters.update({k: v for k, v in ck.counters.items() if not k.startswith("block_")})
    return sim


def open_budget(sim) -> float:
    """E minus what the open boundaries brought in plus what they took out."""
    c = sim.counters
    return (sim.totals()["total"] - float(c.get("injected_energy", 0.0))
            + float(c.get("accreted_energy", 0.0)) + float(c.get("ejected_energy", 0.0)))


def advance(sim, span):
    t_end = sim.time + span
    e0 = sim.totals()
    b0 = open_budget(sim)
    steps = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while sim.time < t_end * (1 - 1e-12):
        sim.step(t_end - sim.time)
        steps += 1
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    e1 = sim.totals()
    c = sim.counters
    updates = int(c.get("block_active", 0)) if sim.block is not None else steps * sim.store.n
    out = {"wall_s": wall, "cpu_s": cpu, "steps": steps, "n_end": sim.store.n,
           "updates_per_particle": updates / max(sim.store.n, 1),
           "energy_change_of_gas": (e1["total"] - e0["total"]) / abs(e0["total"]),
           "budget_change": open_budget(sim) - b0,
           "budget_change_over_E": (open_budget(sim) - b0) / abs(e0["total"])}
    if sim.block is not None:
        lev = sim.store["time_level"]
        out["level_counts"] = np.bincount(lev, minlength=int(lev.max()) + 1).tolist()
        out["woken"] = int(c.get("block_woken", 0))
    return out


def save_state(sim, path):
    s = sim.store
    by_id = np.argsort(s["ids"], kind="stable")
    np.savez(path, time=sim.time, **{f: s[f][by_id] for f in s.field_names})


def _split_modes(text):
    modes = [m for m in text.split(",") if m]
    # ':KEY,KEY' lists split on the commas too: glue them back to their mode
    out = []
    for m in modes:
        if out and m in COEFFICIENTS:
            out[-1] += "," + m
        else:
            out.append(m)
    for m in out:
        parse_mode(m)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--span", type=float, default=2e-3)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--save", metavar="PREFIX")
    ap.add_argument("--checkpoint", metavar="PATH",
                    help="start from this checkpoint (default: the run's newest valid one)")
    ap.add_argument("--modes", default="global,block",
                    help="comma-separated modes (default global,block; see the module doc)")
    ap.add_argument("--tag", default="", help="suffix of the JSON file's name")
    args = ap.parse_args(argv)
    path = args.checkpoint or newest_valid_checkpoint(args.run)
    ck = read_checkpoint(path)
    modes = _split_modes(args.modes)
    runs = {m: [] for m in modes}
    for _ in range(args.repeat):
        for mode in runs:
            sim = start(ck, *parse_mode(mode))
            runs[mode].append(advance(sim, args.span))
            print(mode, runs[mode][-1], flush=True)
            if args.save:
                save_state(sim, f"{args.save}_{mode}.npz")
    med = {m: float(np.median([r["wall_s"] for r in rs])) for m, rs in runs.items()}
    med_cpu = {m: float(np.median([r["cpu_s"] for r in rs])) for m, rs in runs.items()}
    result = {"run": args.run, "checkpoint": path, "time": ck.time, "n": ck.n_total,
              "span": args.span, "machine": f"{platform.node()} {platform.processor()} "
              f"{os.cpu_count()} cpus", "runs": runs, "median_wall_s": med,
              "median_cpu_s": med_cpu}
    if "global" in med and "block" in med:
        result["speedup"] = med["global"] / med["block"]
        result["speedup_cpu"] = med_cpu["global"] / med_cpu["block"]
        print(f"speed-up (median wall, global / block): {result['speedup']:.2f}; "
              f"in CPU time {result['speedup_cpu']:.2f}")
    for mode, rs in runs.items():
        r = rs[-1]
        print(f"{mode:24s} steps {r['steps']:7d}  updates/N {r['updates_per_particle']:8.1f}  "
              f"median wall {med[mode]:8.2f} s  budget change {r['budget_change']:+.3e} "
              f"({r['budget_change_over_E']:+.2e} of |E|)")
    os.makedirs(RESULTS, exist_ok=True)
    name = os.path.basename(os.path.normpath(args.run)) + args.tag
    with open(os.path.join(RESULTS, f"block_speedup_{name}.json"), "w") as f:
        json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
