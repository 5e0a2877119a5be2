"""Summation density of a uniform gas per scheme: a perfect periodic lattice, 1D-3D.

    python benchmarks/scheme_density.py            # writes benchmarks/results/scheme_density.{json,txt}

Every particle of a perfect lattice has the same neighbourhood, so rho / rho_true
is one number per (scheme, dimension, h/dx); beside it, the mean over a lattice
jittered by up to 0.3 dx per axis (seed 1).  The table gives them for h = dx,
1.5 dx, 2 dx and 3 dx with each scheme's defaults (GASPHER truncated at the
default l = 4).  Densities are divided by the kernel's weight (2 for eq. 8's
printed 1D form), i.e. they are the physical densities the dynamics see.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from psph.density_check import kernel_weight
from psph.scene import SCHEMES, resolve
from psph.simulation import Simulation

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
RATIOS = (1.0, 1.5, 2.0, 3.0)


#: the rows: each scheme with its defaults, and GASPHER with the volume self term
VARIANTS = [(name, name, {}) for name in SCHEMES] + [
    ("gasper+volume", "gasper", {"self_term": "volume"})]


def lattice_ratio(scheme, dim, ratio, cutoff=4.0, jitter=0.0, **kernel):
    """rho / rho_true on a periodic lattice (min, max, mean over the particles)."""
    support = cutoff if scheme != "sph" else 2.0
    # the box must hold the support twice over (no particle meets its own image twice)
    n = max({1: 64, 2: 24, 3: 12}[dim], int(np.ceil(2 * support * ratio)) + 2)
    scene = resolve({
        "scene": {"name": "density", "dimension": dim, "end_time": 1.0},
        "kernel": {"scheme": scheme, "h": ratio / n, "cutoff": cutoff, **kernel},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n, "rho": 1.0, "jitter": jitter},
    })
    sim = Simulation(scene)
    rho = sim.store["density"] / kernel_weight(scene)
    return float(rho.min()), float(rho.max()), float(rho.mean())


def main():
    rows = []
    lines = ["rho / rho_true on a perfect periodic lattice (in brackets: the mean on one "
             "jittered by up to 0.3 dx per axis); each scheme's defaults, l = 4",
             f"{'scheme':13} {'dim':>3} " + "".join(f"{f'h = {r:g} dx':>18}" for r in RATIOS)]
    for label, scheme, kernel in VARIANTS:
        for dim in (1, 2, 3):
            cells = []
            for ratio in RATIOS:
                lo, hi, _ = lattice_ratio(scheme, dim, ratio, **kernel)
                _, _, jittered = lattice_ratio(scheme, dim, ratio, jitter=0.3, **kernel)
                rows.append({"scheme": label, "dim": dim, "h_over_dx": ratio, "min": lo,
                             "max": hi, "jittered_mean": jittered})
                cells.append(f"{0.5 * (lo + hi):.4f} ({jittered:.4f})")
            lines.append(f"{label:13} {dim:>3} " + "".join(f"{c:>18}" for c in cells))
            print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "scheme_density.json"), "w") as f:
        json.dump({"meta": {"date": time.strftime("%Y-%m-%d %H:%M"), "cutoff": 4.0,
                            "jitter": 0.3},
                   "rows": rows}, f, indent=1)
    with open(os.path.join(RESULTS, "scheme_density.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
