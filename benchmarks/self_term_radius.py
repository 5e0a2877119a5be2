"""Why no fixed GASPHER self term reads a uniform gas to 1 % in 2D and 3D.

    python benchmarks/self_term_radius.py     # writes benchmarks/results/self_term_radius.{json,txt}

GASPHER's kernel (eq. 8), W = C_d exp(-r^2/h^2) / r^(d-1), weights the shell
at r by exp(-r^2/h^2) dr whatever the dimension.  The paper's density leaves
out j = i, so a particle's own share is missing, and every self term psph
tries is "the weight of a ball of radius R around i", i.e.

    rho_i = sum_{j != i} m_j W_ij / erfc(R / h).

For a particle set with pair correlation g(r) the mean of the sum over
j != i is rho * (1 + (2 / (sqrt(pi) h)) int_0^inf (g(r) - 1) exp(-r^2/h^2) dr),
so the ball that makes the estimate exact is, for h much larger than the
spacing dx, R_eff = -int_0^inf (g(r) - 1) dr: a property of how the
particles are arranged, not of the particle volume.  This script measures
R_eff / dx = (h / dx) erfcinv(S / rho) from the sum S over j != i on

* a perfect periodic lattice (line, square, simple cubic): every particle's
  S is the lattice sum, computed directly over the lattice points within
  l h (l = 5),
* the same lattice jittered by up to 0.3 dx per axis (seed 1, periodic box of
  ``n`` spacings, the mean over its particles),

and compares it with the radius of the particle's own volume (a ball of
volume dx^d, what ``self_term = "volume"`` uses): 0.5 dx in 1D, 0.564 dx in
2D, 0.620 dx in 3D.
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np
from scipy.special import erfcinv
from scipy.spatial import cKDTree

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
RATIOS = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
JITTER_RATIOS = (1.0, 1.5, 2.0, 3.0)
CUTOFF = 5.0
UNIT_BALL = {1: 2.0, 2: math.pi, 3: 4.0 * math.pi / 3.0}
SPHERE = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}


def shell_weight(r, h, dim):
    """m W / rho for unit spacing: the unit-normalised GASPHER kernel times dx^d = 1."""
    norm = 2.0 / (SPHERE[dim] * math.sqrt(math.pi) * h)
    return norm * np.exp(-(r / h) ** 2) / r ** (dim - 1)


def lattice_sum(dim, ratio):
    """S / rho on the perfect lattice of unit spacing with h = ratio."""
    reach = int(math.ceil(CUTOFF * ratio))
    axis = np.arange(-reach, reach + 1, dtype=float)
    grid = np.stack(np.meshgrid(*([axis] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
    r = np.sqrt((grid ** 2).sum(axis=1))
    r = r[(r > 0) & (r <= CUTOFF * ratio)]
    return float(shell_weight(r, ratio, dim).sum())


def jittered_sum(dim, ratio, jitter=0.3, seed=1):
    """Mean S / rho over a periodic lattice of unit spacing jittered by up to ``jitter``."""
    n = max({1: 400, 2: 48, 3: 20}[dim], int(math.ceil(2 * CUTOFF * ratio)) + 2)
    rng = np.random.default_rng(seed)
    axis = np.arange(n) + 0.5
    pos = np.stack(np.meshgrid(*([axis] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
    pos = np.mod(pos + rng.uniform(-jitter, jitter, pos.shape), n)
    tree = cKDTree(pos, boxsize=n)
    pairs = tree.query_pairs(CUTOFF * ratio, output_type="ndarray")
    d = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    d -= n * np.round(d / n)
    r = np.sqrt((d ** 2).sum(axis=1))
    w = shell_weight(r[r > 0], ratio, dim)
    # each pair counts for both particles; the mean over particles of S_i
    return float(2.0 * w.sum() / pos.shape[0])


def effective_radius(s, ratio):
    """R / dx that makes S / erfc(R / h) = rho."""
    return float(ratio * erfcinv(s))


def main():
    rows = []
    lines = ["R_eff / dx: the self-term ball that reads a uniform gas exactly, "
             f"from the sum over j != i (GASPHER, unit normalisation, l = {CUTOFF:g})",
             f"{'set':10} {'dim':>3} {'R_vol/dx':>9} " + "".join(f"{f'h={r:g}dx':>10}"
                                                            for r in RATIOS)]
    for dim in (1, 2, 3):
        r_vol = (1.0 / UNIT_BALL[dim]) ** (1.0 / dim)
        for kind in ("lattice", "jittered"):
            cells = []
            for ratio in RATIOS:
                if kind == "jittered" and ratio not in JITTER_RATIOS:
                    cells.append("")
                    continue
                s = lattice_sum(dim, ratio) if kind == "lattice" else jittered_sum(dim, ratio)
                r_eff = effective_radius(s, ratio)
                # what the volume self term reads here (the Newton solution for the
                # fixed S has R = r_vol (rho_true / rho)^(1/d); to first order it is
                # S / erfc(r_vol / h))
                volume_reads = s / math.erfc(r_vol / ratio)
                rows.append({"set": kind, "dim": dim, "h_over_dx": ratio, "sum_over_rho": s,
                             "r_eff_over_dx": r_eff, "r_volume_over_dx": r_vol,
                             "volume_term_reads_first_order": volume_reads})
                cells.append(f"{r_eff:.4f}")
            lines.append(f"{kind:10} {dim:>3} {r_vol:9.4f} " + "".join(f"{c:>10}" for c in cells))
            print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "self_term_radius.json"), "w") as f:
        json.dump({"meta": {"date": time.strftime("%Y-%m-%d %H:%M"), "cutoff": CUTOFF,
                            "jitter": 0.3}, "rows": rows}, f, indent=1)
    with open(os.path.join(RESULTS, "self_term_radius.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
