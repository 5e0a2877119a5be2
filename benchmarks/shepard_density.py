"""How well each GASPHER self term reads a uniform gas: rho / rho_true - 1 on periodic lattices.

    python benchmarks/shepard_density.py

For 1D (64 particles), 2D (24^2) and 3D (14^3) periodic lattices of unit density,
perfect and 0.3 dx jittered (seeded), and the same number of points relaxed into a
glass in 2D and 3D (``[setup] glass_iterations = 200``: random points, a soft
repulsion; the nearest-neighbour distances of each glass are printed), h = 0.99 (h / dx) dx for
h / dx = 1, 1.5, 2, 3,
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


GLASS_ITERATIONS = 200


def scene(dim, k, ratio, arrangement, self_term):
    setup = {"kind": "lattice", "n_per_axis": k, "rho": 1.0, "seed": 2}
    if arrangement == "glass":
        setup["glass_iterations"] = GLASS_ITERATIONS
    else:
        setup["jitter"] = arrangement
    return resolve({"scene": {"name": "bias", "dimension": dim, "end_time": 1.0},
                    "kernel": {"type": "gasper", "h": 0.99 * ratio / k, "cutoff": 4.0,
                               "self_term": self_term},
                    "boundaries": {"periodic": ["x", "y", "z"][:dim]},
                    "setup": setup}, "shepard_density")


def bias(dim, k, ratio, arrangement, self_term):
    return float(np.mean(Simulation(scene(dim, k, ratio, arrangement, self_term))
                         .store["density"])) - 1.0


def nearest_neighbour(dim, k, arrangement):
    """min, mean and rms scatter of the nearest-neighbour distance, in spacings."""
    from scipy.spatial import cKDTree

    from psph.setups import SETUPS

    sc = scene(dim, k, 1.0, arrangement, "volume")
    x = SETUPS["lattice"].build(sc).arrays["position"][:, :dim]
    d = cKDTree(x, boxsize=1.0).query(x, k=2)[0][:, 1] * k
    return d.min(), d.mean(), d.std()


def main() -> int:
    lines = ["python benchmarks/shepard_density.py: mean rho / rho_true - 1, GASPHER l = 4",
             "dim  self term  lattice          h/dx = " + "  ".join(f"{r:>7g}" for r in RATIOS)]
    for dim, k in ((1, 64), (2, 24), (3, 14)):
        sets = (0.0, 0.3) if dim == 1 else (0.0, 0.3, "glass")  # no 1D glass: the lattice
        if dim > 1:
            nn = nearest_neighbour(dim, k, "glass")
            lines.append(f"{dim}D glass ({GLASS_ITERATIONS} iterations): nearest neighbour "
                         f"min {nn[0]:.3f} dx, mean {nn[1]:.3f} dx, rms {nn[2]:.3f} dx")
            print(lines[-1], flush=True)
        for st in ("volume", "shepard"):
            for arrangement in sets:
                row = [bias(dim, k, r, arrangement, st) for r in RATIOS]
                name = ("glass" if arrangement == "glass" else "perfect" if arrangement == 0
                        else f"jitter {arrangement:g} dx")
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
