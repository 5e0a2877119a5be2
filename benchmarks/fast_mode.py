"""What the bitwise promise costs: the whole step in the bitwise and the fast mode.

The problem of ``psph bench step`` (3D jittered periodic lattice, fixed h, summation
density, ideal gas, Monaghan AV, one force evaluation per step) at N particles,
GASPHER l = 3 with about 100 neighbours and the cubic spline with about 57, each
in ``[parallel] reproducibility = "bitwise"`` (the default: gather loops, fixed
summation order) and ``"fast"`` (each pair once, fastmath: psph.physics.pairs_once).

Both simulations are built in one process and stepped alternately (bitwise,
fast, bitwise, ...), so the two modes see the same machine load; the figure is
the median over the steps of the thread's CPU time, per step and per loop.

Usage::

    python benchmarks/fast_mode.py                # N = 97 336 (46^3), 7 steps each
    python benchmarks/fast_mode.py --n 32768 --steps 5
Writes benchmarks/results/fast_mode_n<N>.{json,txt}.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from psph.bench_step import _LoopClock, machine_info, step_scene  # noqa: E402
from psph.simulation import Simulation  # noqa: E402

#: (kernel, mean neighbours inside the support): psph's two reference settings
SETTINGS = (("gasper", 100.0), ("cubic", 57.0))


def measure(n: int, steps: int, kernel: str, neighbours: float) -> dict:
    clock = _LoopClock()
    sims = {}
    for mode in ("bitwise", "fast"):
        sims[mode] = Simulation(step_scene(3, n, kernel, neighbours=neighbours,
                                           reproducibility=mode))
        rng = np.random.default_rng(5)        # the same motion in both: the AV works
        sims[mode].store["velocity"][:] = rng.normal(scale=0.05, size=(n, 3))
        sims[mode].step()                     # compile / load, first grid
    per = {m: [] for m in sims}
    with clock.installed():
        clock.take()
        for _ in range(steps):
            for mode, sim in sims.items():
                c0 = time.thread_time()
                sim.step()
                cpu = time.thread_time() - c0
                calls, oc, _ = clock.take()
                per[mode].append({"step": cpu - oc,
                                  "density": sum(c[1] for c in calls if c[0] == "density"),
                                  "force": sum(c[1] for c in calls if c[0] == "force")})
    a, b = sims["bitwise"].store, sims["fast"].store
    scale = np.max(np.abs(a["acceleration"]))
    out = {"kernel": kernel, "n": n, "steps": steps,
           "mean_neighbours": float(np.mean(a["neighbours"])),
           "acceleration_difference_after_steps": float(
               np.max(np.abs(a["acceleration"] - b["acceleration"])) / scale)}
    for mode, rows in per.items():
        med = {k: statistics.median(r[k] for r in rows) for k in ("step", "density", "force")}
        out[mode] = dict(med, updates_per_s=n / med["step"],
                         outside_loops_share=1.0 - (med["density"] + med["force"]) / med["step"])
    out["step_ratio"] = out["bitwise"]["step"] / out["fast"]["step"]
    out["density_ratio"] = out["bitwise"]["density"] / out["fast"]["density"]
    out["force_ratio"] = out["bitwise"]["force"] / out["fast"]["force"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=97336, help="particles (a cube; default 46^3)")
    ap.add_argument("--steps", type=int, default=7, help="timed steps per mode (default 7)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    args = ap.parse_args(argv)
    machine = machine_info()
    load0 = os.getloadavg()
    results = [measure(args.n, args.steps, k, nb) for k, nb in SETTINGS]
    load1 = os.getloadavg()
    lines = [f"python benchmarks/fast_mode.py --n {args.n} --steps {args.steps}",
             f"machine: {machine['cpu_model']}, {machine['cores']} cores; load average "
             f"{load0[0]:.1f} at start, {load1[0]:.1f} at end; medians of the thread's CPU "
             "time, modes stepped alternately in one process", ""]
    for r in results:
        lines.append(f"{r['kernel']:7s} N = {r['n']}, {r['mean_neighbours']:.1f} neighbours:")
        for mode in ("bitwise", "fast"):
            m = r[mode]
            lines.append(f"  {mode:8s} {m['updates_per_s']:.3g} updates/s; step {m['step']:.4f} s "
                         f"(density {m['density']:.4f}, force {m['force']:.4f}, outside the "
                         f"loops {100 * m['outside_loops_share']:.0f} %)")
        lines.append(f"  bitwise / fast: step {r['step_ratio']:.2f}, density loop "
                     f"{r['density_ratio']:.2f}, force loop {r['force_ratio']:.2f}; "
                     f"max |a_bitwise - a_fast| / max |a| after {r['steps'] + 1} steps "
                     f"{r['acceleration_difference_after_steps']:.2g}")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    os.makedirs(args.out, exist_ok=True)
    base = os.path.join(args.out, f"fast_mode_n{args.n}")
    with open(base + ".txt", "w") as f:
        f.write(text)
    with open(base + ".json", "w") as f:
        json.dump({"machine": machine, "load_average": [load0, load1], "results": results}, f,
                  indent=1)
    print(f"wrote {base}.txt, {base}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
