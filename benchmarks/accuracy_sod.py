"""Sod-tube accuracy study: L1 density error against h/dx for each kernel.

    python benchmarks/accuracy_sod.py [--scene jobs/sod_a.toml] [--fine] [--quick]

Runs the scene for every kernel and a range of h / dx at the scene's particle
count (and with --fine at 4x the particles, h scaled with the spacing), prints
a table of the four L1 errors, the shock offset, the run time and the steps,
and writes benchmarks/results/accuracy_<scene>.json and .txt.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np

from psph.analysis.shocktube import compare_snapshot
from psph.kernels import get_kernel
from psph.run import run_scene
from psph.scene import load_scene

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def study(scene_path, ratios, kernels, factor=1, extra=()):
    rows = []
    base = load_scene(scene_path)
    n0 = base.setup.n_particles
    dx0 = (base.setup.x_max - base.setup.x_min) / (n0 - 1)
    n = (n0 - 1) * factor + 1
    dx = dx0 / factor
    for kernel, norm, self_term in kernels:
        for ratio in ratios:
            h = ratio * dx
            # walls at least as thick as the kernel support, so no particle leaks through
            support = get_kernel(kernel, base.dim, base.kernel.cutoff).support
            n_fixed = max(5 * factor, int(np.ceil(support * ratio)) + 1)
            sets = [f"kernel.type={kernel}", f"kernel.h={h!r}", f"setup.n_particles={n}",
                    f"kernel.normalisation={norm}", f"kernel.self_term={self_term}",
                    f"setup.n_fixed={n_fixed}", *extra]
            scene = load_scene(scene_path, overrides=sets)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                s = run_scene(scene, tmp, progress=False, overwrite=True)
                wall = time.perf_counter() - t0
                _, err = compare_snapshot(s.snapshots[-1], os.path.join(tmp, "c.png"))
            shock = err.get("shock") or {}
            row = {"kernel": kernel, "normalisation": norm, "self_term": self_term, "n": n, "h_over_dx": ratio, "h": h,
                   "L1_density": err["density"], "L1_internal_energy": err["internal_energy"],
                   "L1_pressure": err["pressure"], "L1_velocity": err["velocity"],
                   "shock_offset_h": shock.get("offset_h", float("nan")), "steps": s.steps, "wall_s": wall}
            rows.append(row)
            print(f"{kernel:8s} {norm:7s} {self_term:6s} n={n:5d} h/dx={ratio:4.2f}  L1 rho {row['L1_density']:.3e}"
                  f"  u {row['L1_internal_energy']:.3e}  p {row['L1_pressure']:.3e}"
                  f"  v {row['L1_velocity']:.3e}  shock {row['shock_offset_h']:+.2f} h"
                  f"  {s.steps} steps {wall:.1f} s", flush=True)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="jobs/sod_a.toml")
    p.add_argument("--fine", action="store_true", help="also 4x the particles")
    p.add_argument("--ratios", type=float, nargs="+", default=[1.0, 1.2, 1.5, 2.0, 2.5, 3.0])
    a = p.parse_args(argv)
    kernels = [("cubic", "unit", "auto"), ("gaussian", "unit", "auto"), ("gasper", "unit", "exclude"),
               ("gasper", "printed", "exclude"), ("gasper", "unit", "volume")]
    rows = study(a.scene, a.ratios, kernels)
    if a.fine:
        rows += study(a.scene, a.ratios, kernels, factor=4)
    name = os.path.splitext(os.path.basename(a.scene))[0]
    os.makedirs(RESULTS, exist_ok=True)
    meta = {"scene": a.scene, "machine": platform.processor() or platform.machine(),
            "python": sys.version.split()[0], "date": time.strftime("%Y-%m-%d %H:%M")}
    with open(os.path.join(RESULTS, f"accuracy_{name}.json"), "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=1)
    print(f"wrote {os.path.join(RESULTS, f'accuracy_{name}.json')}")


if __name__ == "__main__":
    main()
