"""Sod A at the paper's 2001 particles: adaptive h (asph, asph_gradh) beside sph and gasper.

    python benchmarks/accuracy_asph.py [--scene jobs/sod_a.toml] [--etas 1.0 1.1 1.2 1.5]

Runs the scene as shipped (2001 particles, h = dx = 0.05 for the constant-h
schemes, the starting guess for the adaptive ones) with each scheme, and the
adaptive schemes for each eta, measures the L1 errors and the shock offset
with ``psph compare``'s norm and writes benchmarks/results/accuracy_asph.json
and .txt.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time

from psph.analysis.shocktube import compare_snapshot
from psph.run import run_scene
from psph.scene import load_scene

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def one(scene_path, sets):
    scene = load_scene(scene_path, overrides=sets)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        s = run_scene(scene, tmp, progress=False, overwrite=True)
        wall = time.perf_counter() - t0
        _, err = compare_snapshot(s.snapshots[-1], os.path.join(tmp, "c.png"))
    shock = err.get("shock") or {}
    return {"sets": list(sets), "L1_density": err["density"],
            "L1_internal_energy": err["internal_energy"], "L1_pressure": err["pressure"],
            "L1_velocity": err["velocity"], "shock_offset_h": shock.get("offset_h"),
            "steps": s.steps, "wall_s": wall}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="jobs/sod_a.toml")
    ap.add_argument("--etas", type=float, nargs="+", default=[1.0, 1.1, 1.2, 1.5])
    args = ap.parse_args(argv)
    runs = [("sph", None), ("gasper", None)]
    runs += [(s, e) for s in ("asph", "asph_gradh") for e in args.etas]
    rows, lines = [], []
    for scheme, eta in runs:
        sets = [f"kernel.scheme={scheme}"] + ([f"kernel.eta={eta!r}"] if eta else [])
        row = one(args.scene, sets) | {"scheme": scheme, "eta": eta}
        rows.append(row)
        line = (f"{scheme:11s} eta {eta if eta else '-':>4}  L1 rho {row['L1_density']:.3e}  "
                f"u {row['L1_internal_energy']:.3e}  p {row['L1_pressure']:.3e}  "
                f"v {row['L1_velocity']:.3e}  shock {row['shock_offset_h']:+.2f} h  "
                f"{row['steps']} steps {row['wall_s']:.0f} s")
        print(line, flush=True)
        lines.append(line)
    os.makedirs(RESULTS, exist_ok=True)
    meta = {"scene": args.scene, "machine": platform.node(), "python": platform.python_version()}
    with open(os.path.join(RESULTS, "accuracy_asph.json"), "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=1)
    with open(os.path.join(RESULTS, "accuracy_asph.txt"), "w") as f:
        f.write(f"python benchmarks/accuracy_asph.py --scene {args.scene} --etas "
                + " ".join(map(str, args.etas)) + "\n" + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
