"""The free-edge figure of the trade-off: the quick free-edge box's energy drift per point.

For each point of ``psph bench tradeoff`` (kernel, l, h / dx) whose support fits
the box's limit, the drift of the mean specific total energy E_tot / M of
``jobs/freeedge_box.toml --preset quick`` (25 x 25 gas, walls on three sides,
free top, T = 2000) run with that kernel at h = (h / dx) x spacing, the walls
as thick as the support (``psph.bench_tradeoff.box_drift``, the sweep's
``box_drift`` column); with the run's CPU time.  The full sweep's CSV predates
that column; this fills it in without rerunning the other figures.

Usage::

    python benchmarks/box_drift.py                          # every point with support <= 6 dx
    python benchmarks/box_drift.py --kernels cubic wendland_c4 --h-over-dx 1 1.5
Writes benchmarks/results/tradeoff_box.csv.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from psph.bench_tradeoff import (MAX_SUPPORT_BOX, box_drift, points,  # noqa: E402
                                 support_h)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernels", nargs="+")
    ap.add_argument("--cutoffs", nargs="+", type=float)
    ap.add_argument("--h-over-dx", nargs="+", type=float, dest="h_over_dx")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "tradeoff_box.csv"))
    a = ap.parse_args(argv)
    pts = [p for p in points(a.kernels, a.cutoffs, a.h_over_dx)
           if support_h(p[0], p[1]) * p[2] <= MAX_SUPPORT_BOX[False]]
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w", newline="") as f:
        f.write(f"# python benchmarks/box_drift.py {' '.join(sys.argv[1:])}\n"
                f"# load average at start: {os.getloadavg()}\n")
        w = csv.writer(f)
        w.writerow(["kernel", "cutoff_l", "h_over_dx", "support_dx", "box_drift", "cpu_s"])
        for i, (k, l, r, _) in enumerate(pts):
            c0 = time.process_time()
            drift = box_drift(k, l, r)
            cpu = time.process_time() - c0
            row = [k, "" if l is None else f"{l:g}", f"{r:g}",
                   f"{support_h(k, l) * r:g}", f"{drift:.6g}", f"{cpu:.1f}"]
            w.writerow(row)
            f.flush()
            print(f"[{i + 1}/{len(pts)}] " + "  ".join(row), flush=True)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
