"""Speed against accuracy: the full ``psph bench tradeoff`` sweep (docs/tradeoff.md).

    PYTHONPATH=. python benchmarks/tradeoff.py              # every point: ~1 h on a loaded 2-core machine
    PYTHONPATH=. python benchmarks/tradeoff.py --plot-only  # redraw the plots from the CSV
    PYTHONPATH=. python benchmarks/tradeoff.py --table      # the CSV as docs/tradeoff.md's table
    PYTHONPATH=. python benchmarks/tradeoff.py --kernels cubic gasper --cutoffs 3 --h-over-dx 1 2

Writes benchmarks/results/tradeoff.csv (one row per point, its header and
benchmarks/results/tradeoff.txt giving the machine, date, load and command) and
the Pareto plots docs/img/tradeoff_{sod,wave1d,wave3d,bias3d}.png.  The same as
``psph bench tradeoff --out benchmarks/results --img docs/img``; see
psph/bench_tradeoff.py for what each figure is.
"""
from __future__ import annotations

import argparse
import os
import sys

from psph.bench_tradeoff import front_table, markdown_table, pareto_plots, read_rows, run_tradeoff

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")
IMG = os.path.join(ROOT, "docs", "img")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny problems")
    p.add_argument("--kernels", nargs="+")
    p.add_argument("--cutoffs", nargs="+", type=float)
    p.add_argument("--h-over-dx", nargs="+", type=float, dest="h_over_dx")
    p.add_argument("--caps", nargs="+", type=int, help="neighbour caps (0 = none, the default)")
    p.add_argument("--stem", help="output name instead of tradeoff[_quick] (e.g. tradeoff_caps)")
    p.add_argument("--plot-only", action="store_true",
                   help="redraw the plots from benchmarks/results/tradeoff.csv")
    p.add_argument("--table", action="store_true",
                   help="print the CSV as the Markdown table of docs/tradeoff.md and each front")
    a = p.parse_args(argv)
    stem = a.stem or ("tradeoff_quick" if a.quick else "tradeoff")
    if a.table:
        rows = read_rows(os.path.join(RESULTS, stem + ".csv"))
        print(markdown_table(rows))
        print(front_table(rows))
        return 0
    if a.plot_only:
        for path in pareto_plots(read_rows(os.path.join(RESULTS, stem + ".csv")), IMG, stem):
            print(f"wrote {path}")
        return 0
    run_tradeoff(a.kernels, a.cutoffs, a.h_over_dx, quick=a.quick, out_dir=RESULTS, img_dir=IMG,
                 command=" ".join(["python benchmarks/tradeoff.py"] + sys.argv[1:]),
                 echo=lambda s: print(s, flush=True), caps=a.caps, stem=a.stem)
    return 0


if __name__ == "__main__":
    sys.exit(main())
