"""Sod A's contact pressure blip with and without artificial conduction and the switch.

    python benchmarks/contact_blip.py

The quick Sod A (501 particles, dx = 0.2, t = 23): for each setting, the blip
max |p / p* - 1| over the particles within 2 length units of the exact contact
and the L1 density error (psph compare's norm).  Prints the table and writes
benchmarks/results/contact_blip.txt.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np

from psph.analysis.shocktube import exact_for_snapshot, l1_errors
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import load_scene

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
SETTINGS = [
    ["kernel.scheme=sph", "kernel.h=0.4"],
    ["kernel.scheme=sph", "kernel.h=0.4", "physics.conduction=1.0"],
    ["kernel.scheme=sph", "kernel.h=0.4", "physics.av_switch=morris_monaghan"],
    ["kernel.scheme=sph", "kernel.h=0.4", "physics.av_switch=cullen_dehnen"],
    ["kernel.scheme=asph"],
    ["kernel.scheme=asph", "physics.conduction=1.0"],
    ["kernel.scheme=asph", "physics.av_switch=morris_monaghan"],
    ["kernel.scheme=asph", "physics.av_switch=cullen_dehnen"],
    ["kernel.scheme=asph_gradh"],
    ["kernel.scheme=asph_gradh", "physics.conduction=1.0"],
]


def blip(sets):
    scene = load_scene("jobs/sod_a.toml", "quick", sets)
    with tempfile.TemporaryDirectory() as d:
        run_scene(scene, d, progress=False)
        snap = read_snapshot(os.path.join(d, "snapshot_0001.h5"))
    sol = exact_for_snapshot(snap)
    xc = sol.x0 + sol.u_star * snap.time
    near = np.abs(snap["position"][:, 0] - xc) < 2.0
    return (float(np.max(np.abs(snap["pressure"][near] / sol.p_star - 1.0))),
            l1_errors(snap, sol=sol)["density"])


def main():
    lines = ["python benchmarks/contact_blip.py  (jobs/sod_a.toml --preset quick)"]
    for sets in SETTINGS:
        b, l1 = blip(sets)
        lines.append(f"{' '.join(sets):70s} blip {b:.3f}  L1 rho {l1:.3e}")
        print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "contact_blip.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
