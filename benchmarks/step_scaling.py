"""Cost growth with N: seconds per step and bytes per particle, 1e4 to 1e6 particles in 3D.

    PYTHONPATH=. python benchmarks/step_scaling.py               # 1e4 .. 1e6, gasper and cubic
    PYTHONPATH=. python benchmarks/step_scaling.py --quick       # N up to 1e5, a check
    PYTHONPATH=. python benchmarks/step_scaling.py --repeats 3   # three runs per point
    PYTHONPATH=. python benchmarks/step_scaling.py --plot-only   # redraw from the CSV
    PYTHONPATH=. python benchmarks/step_scaling.py --table       # the CSV as a Markdown table
    PYTHONPATH=. python benchmarks/step_scaling.py --profile 1000000   # where a step's time goes

The ``psph bench step`` scene (jittered periodic lattice, hydro + Monaghan AV,
fixed h for about 100 neighbours) at N = 1e4, 3e4, 1e5, 3e5, 1e6 (nearest
cubes), each run in a fresh process, one at a time: median thread CPU and wall
seconds per step, peak RSS per particle, the exponent a of t ~ N^a by least
squares on log-log, and where the memory of the largest N goes.  Writes
benchmarks/results/step_scaling.{csv,txt}, step_scaling_inventory.json and the
plot docs/img/step_scaling.png (``--quick``: step_scaling_quick.* and its plot in
benchmarks/results/).  The same as ``psph bench scaling``; psph/bench_scaling.py
says what each figure is.  (benchmarks/scaling.py is the MPI strong/weak scaling.)
"""
from __future__ import annotations

import argparse
import os
import sys

from psph.bench_scaling import (KERNELS, REPEATS, STEPS, markdown_table, plot, profile_step,
                                read_rows, run_scaling)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")
IMG = os.path.join(ROOT, "docs", "img")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="N up to 1e5")
    p.add_argument("--kernels", nargs="+", default=list(KERNELS))
    p.add_argument("--sizes", nargs="+", type=int)
    p.add_argument("--steps", type=int, default=STEPS)
    p.add_argument("--repeats", type=int, default=REPEATS)
    p.add_argument("--neighbours", type=float)
    p.add_argument("--no-inventory", dest="inventory", action="store_false")
    p.add_argument("--plot-only", action="store_true", help="redraw the plot from the CSV")
    p.add_argument("--table", action="store_true", help="print the CSV as a Markdown table")
    p.add_argument("--profile", type=int, metavar="N",
                   help="cProfile two steps at N particles of the first kernel (printed only)")
    a = p.parse_args(argv)
    if a.profile:
        per_step, rows = profile_step(a.kernels[0], a.profile, neighbours=a.neighbours)
        print(f"{a.kernels[0]}, N = {a.profile} (nearest cube): {per_step:.3f} CPU s per step; "
              "share of the step's thread CPU time, cumulative and own:")
        for cum, own, name in rows:
            print(f"  {100 * cum:5.1f} %  {100 * own:5.1f} %  {name}")
        return 0
    stem = "step_scaling_quick" if a.quick else "step_scaling"
    img = RESULTS if a.quick else IMG
    if a.table or a.plot_only:
        rows = read_rows(os.path.join(RESULTS, stem + ".csv"))
        if a.table:
            print(markdown_table(rows))
        if a.plot_only:
            print("wrote", plot(rows, os.path.join(img, stem + ".png")))
        return 0
    run_scaling(a.kernels, a.sizes, a.steps, a.repeats, a.neighbours, quick=a.quick,
                out_dir=RESULTS, img_dir=img, inventory=a.inventory,
                command=" ".join(["python benchmarks/step_scaling.py"] + sys.argv[1:]),
                echo=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
