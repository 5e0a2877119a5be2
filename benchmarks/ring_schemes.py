"""The paper's B4 ring, inviscid: how far each scheme's artificial viscosity spreads it.

    .venv/bin/python benchmarks/ring_schemes.py [--quick] [--schemes sph,gasper,...]
                                                [--variants none,mm,cd]

The paper's B4 test removes the pressure force and the physical viscosity and
keeps only the artificial viscosity (alpha = 1, beta = 2, isothermal c_s =
0.05): a correct inviscid code keeps the Keplerian ring as it is, and what
spreading there is measures the dissipation a scheme puts into a shear flow.
The paper expects GASPHER to spread least and ASPH most.  For each scheme
(and viscosity switch), ``psph run jobs/ring.toml --set physics.viscosity=none
--set kernel.scheme=S`` to t = 0.593 (the scene's end, tau = 0.05 at the
nominal nu = c_s h the paper uses to turn time into tau), then from the last
snapshot (psph.analysis.ring):

* the best-fitting tau of eq. B1 and nu_eff / (c_s h) = (tau_fit - tau0) /
  (12 c_s h t): the viscosity that would spread the ring as far,
* the L1 error of Sigma(r) against eq. B1 at the starting tau0 = 0.018 (how
  far the ring moved from where it started: 0 is a perfect inviscid code,
  up to counting noise, 0.032 for 4000 and 0.010 for 40 000 particles).

Caveat (jobs/ring.toml): rings that start on circular orbits need about
1/Omega to build the radial drift eq. B1 assumes, and t = 0.593 is shorter:
even a viscosity nu spreads the ring only part of the way, so nu_eff here
ranks the schemes; it is not the viscosity of a steady flow.

Writes ``benchmarks/results/ring_schemes[_quick].{csv,txt}``.
"""
from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from psph.analysis.ring import ring_fit_tau, ring_l1_error  # noqa: E402
from psph.io.snapshot import read_snapshot  # noqa: E402
from psph.scene import SCHEMES  # noqa: E402

RESULTS = os.path.join(ROOT, "benchmarks", "results")
VARIANTS = {"none": [], "mm": ["physics.av_switch=morris_monaghan"],
            "cd": ["physics.av_switch=cullen_dehnen"]}


def run(scheme, variant, quick, runs):
    out = os.path.join(runs, f"ring_{scheme}_{variant}" + ("_quick" if quick else ""))
    sets = ["physics.viscosity=none", f"kernel.scheme={scheme}"] + VARIANTS[variant]
    cmd = [sys.executable, "-m", "psph.cli", "run", os.path.join(ROOT, "jobs", "ring.toml"),
           "--out", out, "--overwrite", "--quiet"] + (["--preset", "quick"] if quick else [])
    for s in sets:
        cmd += ["--set", s]
    start = time.time()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.time() - start
    if done.returncode != 0:
        return {"scheme": scheme, "variant": variant, "status":
                done.stderr.strip().splitlines()[-1][:200], "wall_s": wall}
    snaps = sorted(f for f in os.listdir(out) if f.startswith("snapshot_"))
    snap = read_snapshot(os.path.join(out, snaps[-1]))
    setup, scene = snap.scene["setup"], snap.scene
    cs_h = float(scene["eos"]["sound_speed"]) * float(scene["kernel"]["h"])
    tau_fit = ring_fit_tau(snap)
    return {"scheme": scheme, "variant": variant, "status": "ok", "wall_s": wall,
            "time": snap.time, "tau_fit": tau_fit,
            "nu_eff_over_cs_h": (tau_fit - setup["tau0"]) / (12.0 * cs_h * snap.time),
            "l1_vs_start": ring_l1_error(snap, tau=setup["tau0"]),
            "l1_vs_nominal": ring_l1_error(snap)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="the 4000-particle quick preset")
    p.add_argument("--schemes", default=",".join(SCHEMES))
    p.add_argument("--variants", default="none,mm,cd")
    p.add_argument("--runs", default=os.path.join(ROOT, "runs", "ring_schemes"))
    args = p.parse_args(argv)
    schemes = [s for s in args.schemes.split(",") if s]
    variants = [v for v in args.variants.split(",") if v]
    for name, allowed, what in ((schemes, SCHEMES, "schemes"), (variants, VARIANTS, "variants")):
        bad = [x for x in name if x not in allowed]
        if bad:
            raise SystemExit(f"ring_schemes.py: error: --{what} {bad[0]!r}: accepted values "
                             f"are {', '.join(allowed)}")
    rows = []
    for scheme in schemes:
        for variant in variants:
            row = run(scheme, variant, args.quick, args.runs)
            rows.append(row)
            print(f"{scheme:13s} {variant:5s} " + (
                f"tau_fit {row['tau_fit']:.4f}  nu_eff/(c_s h) {row['nu_eff_over_cs_h']:.3f}  "
                f"L1 vs start {row['l1_vs_start']:.3f}  ({row['wall_s']:.0f} s)"
                if row["status"] == "ok" else row["status"]), flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    stem = os.path.join(RESULTS, "ring_schemes" + ("_quick" if args.quick else ""))
    cols = ("scheme", "variant", "status", "time", "tau_fit", "nu_eff_over_cs_h",
            "l1_vs_start", "l1_vs_nominal", "wall_s")
    with open(stem + ".csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with open(stem + ".txt", "w") as f:
        f.write(f"ring B4, inviscid (pressure off, physical viscosity off), "
                f"{'quick 4000' if args.quick else '40 000'} particles, "
                f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load "
                f"{os.getloadavg()[0]:.1f}\n")
        f.write(f"{'scheme':13s} {'switch':6s} {'tau_fit':>8s} {'nu_eff/(c_s h)':>15s} "
                f"{'L1 vs start':>12s} {'L1 vs tau(nu=c_s h)':>20s}\n")
        for r in rows:
            if r["status"] != "ok":
                f.write(f"{r['scheme']:13s} {r['variant']:6s} {r['status']}\n")
                continue
            f.write(f"{r['scheme']:13s} {r['variant']:6s} {r['tau_fit']:8.4f} "
                    f"{r['nu_eff_over_cs_h']:15.3f} {r['l1_vs_start']:12.3f} "
                    f"{r['l1_vs_nominal']:20.3f}\n")
    print(f"wrote {stem}.csv and {stem}.txt")


if __name__ == "__main__":
    main()
