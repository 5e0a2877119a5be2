"""Remeasure one figure of an existing trade-off CSV after a fix, leaving the others.

    python benchmarks/tradeoff_refresh.py --kernels gasper_paper --figure sod

For every row of ``benchmarks/results/tradeoff.csv`` (or ``--csv``) whose kernel is
listed, the figure is measured again with the same functions the sweep uses
(``psph.bench_tradeoff``): ``sod`` (Sod L1(rho), steps, CPU per particle-step) or
``box`` (the quick free-edge box's drift).  The CSV is rewritten in place with a
header line that says which rows and column were remeasured, when, and by this
command; every other cell is kept as it was.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from psph.bench_tradeoff import COLUMNS, _fmt, box_drift, sod_error  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernels", nargs="+", required=True)
    ap.add_argument("--figure", choices=("sod", "box"), required=True)
    ap.add_argument("--csv", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "tradeoff.csv"))
    a = ap.parse_args(argv)
    with open(a.csv) as f:
        lines = f.readlines()
    head = [line for line in lines if line.startswith("#")]
    rows = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    done = 0
    for r in rows:
        if r["kernel"] not in a.kernels:
            continue
        l = float(r["cutoff_l"]) if r["cutoff_l"] else None
        ratio = float(r["h_over_dx"])
        cap = 0 if r.get("neighbour_cap", "none") in ("", "none") else int(r["neighbour_cap"])
        if a.figure == "sod":
            try:
                l1, steps, cpu = sod_error(r["kernel"], l, ratio, None, cap)
            except (RuntimeError, ValueError) as exc:
                l1, steps, cpu = math.nan, "", math.nan
                print(f"  {r['kernel']} l={l} h/dx={ratio}: {exc}")
            r["sod_l1_rho"], r["sod_steps"], r["sod_cpu_s_per_particle_step"] = (
                _fmt(l1), str(steps), _fmt(cpu))
        else:
            r["box_drift"] = _fmt(box_drift(r["kernel"], l, ratio, cap))
        done += 1
        print(f"[{done}] {r['kernel']} l={r['cutoff_l']} h/dx={r['h_over_dx']}: "
              f"sod {r.get('sod_l1_rho')} box {r.get('box_drift', '')}", flush=True)
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    head.append(f"# {when}: {a.figure} remeasured for {', '.join(a.kernels)} ({done} rows) by "
                f"python benchmarks/tradeoff_refresh.py {' '.join(sys.argv[1:])}\n")
    cols = [c for c in COLUMNS if c in rows[0]] if rows else COLUMNS
    with open(a.csv, "w", newline="") as f:
        f.writelines(head)
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
