"""How well each GASPHER self term reads a uniform gas: rho / rho_true - 1 on periodic lattices.

    python benchmarks/shepard_density.py

For 1D (64 particles), 2D (24^2) and 3D (14^3) periodic lattices of unit density,
perfect and 0.3 dx jittered (seeded), h = 0.99 (h / dx) dx for h / dx = 1, 1.5, 2, 3,
l = 4: the mean summation density of GASPHER with ``self_term = "volume"`` (the
``gasper`` scheme's) and ``"shepard"`` (psph.simulation: GASPHER's sum over the
neighbours' cubic-spline volumes at 2 h), minus 1.  Writes
benchmarks/results/shepard_density.txt.
"""
from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from psph.scene import resolve  # noqa: E402
from psph.simulation import Simulation  # noqa: E402

RATIOS = (1.0, 1.5, 2.0, 3.0)


def bias(dim, k, ratio, jitter, self_term):
    sc = resolve({"scene": {"name": "bias", "dimension": dim, "end_time": 1.0},
                  "kernel": {"type": "gasper", "h": 0.99 * ratio / k, "cutoff": 4.0,
                             "self_term": self_term},
                  "boundaries": {"periodic": ["x", "y", "z"][:dim]},
                  "setup": {"kind": "lattice", "n_per_axis": k, "rho": 1.0, "jitter": jitter,
                            "seed": 2}}, "shepard_density")
    return float(np.mean(Simulation(sc).store["density"])) - 1.0


def main() -> int:
    lines = ["python benchmarks/shepard_density.py: mean rho / rho_true - 1, GASPHER l = 4",
             "dim  self term  lattice          h/dx = " + "  ".join(f"{r:>7g}" for r in RATIOS)]
    for dim, k in ((1, 64), (2, 24), (3, 14)):
        for st in ("volume", "shepard"):
            for jitter in (0.0, 0.3):
                row = [bias(dim, k, r, jitter, st) for r in RATIOS]
                name = "perfect" if jitter == 0 else f"jitter {jitter:g} dx"
                lines.append(f"{dim}D   {st:9s}  {name:15s}  "
                             + "  ".join(f"{x:+7.4f}" for x in row))
                print(lines[-1], flush=True)
    out = os.path.join(os.path.dirname(__file__), "results", "shepard_density.txt")
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
