"""Summation density of a uniform gas: how far below the truth, per kernel and h/dx.

    python benchmarks/density_lattice.py

A periodic box of unit density on a lattice jittered by 0.3 spacings (every
axis), for h = dx, 2 dx and 4 dx: the mean and spread of rho / rho_true for
the cubic spline, the Gaussian, GASPHER as the paper writes it (self term
excluded) and GASPHER with the self-consistent volume self term
(``kernel.self_term = "volume"``).  Writes benchmarks/results/density_lattice.{json,txt}.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from psph.scene import resolve
from psph.simulation import Simulation

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
N_PER_AXIS = {1: 400, 2: 48, 3: 20}
VARIANTS = [("cubic", "auto"), ("gaussian", "auto"), ("gasper", "exclude"), ("gasper", "volume")]


def measure(dim, kernel, self_term, ratio, jitter=0.3, cutoff=3.0):
    n = N_PER_AXIS[dim]
    sim = Simulation(resolve({
        "scene": {"name": "density", "dimension": dim, "end_time": 1.0},
        "kernel": {"type": kernel, "h": ratio / n, "cutoff": cutoff, "self_term": self_term},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n, "jitter": jitter, "rho": 1.0},
    }))
    rho = sim.store["density"]
    return float(rho.mean()), float(rho.std()), float(sim.store["neighbours"].mean())


def main():
    rows = []
    lines = ["rho / rho_true on a periodic lattice jittered by 0.3 dx (mean +- std, neighbours)",
             f"{'dim':>3} {'kernel':9} {'self term':9} " + "".join(f"{f'h = {r:g} dx':>30}" for r in (1, 2, 4))]
    for dim in (1, 2, 3):
        for kernel, st in VARIANTS:
            cells = []
            for ratio in (1.0, 2.0, 4.0):
                mean, std, nngb = measure(dim, kernel, st, ratio)
                rows.append({"dim": dim, "kernel": kernel, "self_term": st, "h_over_dx": ratio,
                             "mean": mean, "std": std, "neighbours": nngb})
                cells.append(f"{mean:.4f} +- {std:.4f} ({nngb:6.0f})")
            lines.append(f"{dim:>3} {kernel:9} {st:9} " + "".join(f"{c:>30}" for c in cells))
            print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "jitter": 0.3, "cutoff": 3.0,
            "n_per_axis": N_PER_AXIS}
    with open(os.path.join(RESULTS, "density_lattice.json"), "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=1)
    with open(os.path.join(RESULTS, "density_lattice.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines[:2]))


if __name__ == "__main__":
    main()
