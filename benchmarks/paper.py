"""The paper's comparisons, rerun: every scheme on the shock tubes (B1, B2) and the free-edge box (B3).

    .venv/bin/python benchmarks/paper.py [--quick] [--schemes sph,gasper,gasper_paper]
                                         [--tests sod_a,sod_b,blast,box] [--ranks N] [--rerun]

For each test and scheme it runs ``psph run jobs/<test>.toml --set kernel.scheme=<scheme>``
(with ``--preset quick`` under ``--quick``; under ``mpirun -n N`` with ``--ranks N``)
into ``runs/paper/<test>_<scheme>[_quick]/``, unless that directory already holds a
finished run of the same resolved scene (``--rerun`` runs it again).  A scheme is only
a name passed to the scene: any scheme ``psph.scene.SCHEMES`` accepts runs here, and
``<scheme>+mm``, ``+cd``, ``+conduction`` add the Morris-Monaghan or Cullen-Dehnen
viscosity switch or artificial conduction (alpha_u = 1), e.g. ``sph+mm+conduction``;
``gasper+volume`` is GASPHER with the volume self term instead of its default Shepard
density.

- Shock tubes (jobs/sod_a.toml and jobs/sod_b.toml: paper B1's two Sod variants;
  jobs/blast.toml: B2's blast wave), the paper's layout (2001 particles, h = dx):
  the L1 errors of ``psph compare`` (psph.analysis.shocktube) against the exact
  solution, the shock offset, and its comparison plot.
- Free-edge box (jobs/freeedge_box.toml, B3): the drift of the mean specific total
  energy at the end and the height of the free front against time
  (psph.analysis.freeedge), plotted for all schemes together, and the particles at
  the end (the paper's Figs. B4 and B5).

Writes ``benchmarks/results/paper[_quick].csv`` (one row per test and scheme),
``paper[_quick].txt`` (the table, with the paper's figures beside), the box's
histories ``paper[_quick]_box_history.csv``, and the plots: ``docs/img/paper_*.png``
for the full runs, ``benchmarks/results/paper_quick_*.png`` for ``--quick``.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import shutil
import subprocess
import sys
import time
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from psph.analysis import freeedge, shocktube  # noqa: E402
from psph.scene import SCHEMES, SceneError, load_scene, validate  # noqa: E402

RESULTS = os.path.join(ROOT, "benchmarks", "results")
IMAGES = os.path.join(ROOT, "docs", "img")

#: test name -> (scene file, what the paper calls it)
TESTS = {
    "sod_a": ("jobs/sod_a.toml", "B1 Sod, rho1/rho2 = 3, eps1/eps2 = 2"),
    "sod_b": ("jobs/sod_b.toml", "B1 Sod, rho1/rho2 = 3, eps1/eps2 = 1"),
    "blast": ("jobs/blast.toml", "B2 blast wave, p1/p2 = 1e4"),
    "box": ("jobs/freeedge_box.toml", "B3 free-edge box"),
}
SHOCK_TUBES = ("sod_a", "sod_b", "blast")

#: the paper's figure for the box (section B3, Fig. B5): the drift of the mean specific
#: total energy by T = 2e4, "about 1e-8" for SPH and ASPH, "about 1e2 times smaller"
#: for GASPHER; the shock tubes are shown as plots only (Figs. B1-B3), no error norms
PAPER_BOX_DRIFT = {"sph": 1e-8, "asph": 1e-8, "asph_gradh": 1e-8,
                   "gasper": 1e-10, "gasper_paper": 1e-10}

COLUMNS = ("test", "scheme", "status", "end_time", "steps", "wall_s", "L1_density",
           "L1_internal_energy", "L1_pressure", "L1_velocity", "shock_offset_h",
           "energy_drift", "relative_drift", "max_abs_drift", "front_start", "front_end",
           "top_end", "paper_drift", "run_dir", "plot")


def _parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="the scenes' quick presets")
    p.add_argument("--schemes", default="sph,gasper,gasper_paper",
                   help="comma-separated kernel.scheme values (default sph,gasper,gasper_paper)")
    p.add_argument("--tests", default="sod_a,sod_b,blast,box",
                   help="comma-separated, of " + ", ".join(TESTS))
    p.add_argument("--ranks", type=int, default=1, help="MPI ranks per run (default 1)")
    p.add_argument("--rerun", action="store_true",
                   help="run again even where a finished run of the same scene exists")
    p.add_argument("--runs", default=os.path.join(ROOT, "runs", "paper"),
                   help="where the runs go (default runs/paper)")
    p.add_argument("--end-time", type=float, default=None,
                   help="stop the box runs at this time instead of the scene's (for a box "
                        "that does not fit the time available)")
    return p


#: what may follow a scheme after "+": the viscosity switches, artificial conduction and
#: GASPHER's volume self term (docs/method.md), e.g. --schemes sph+conduction,gasper+volume
VARIANTS = {"mm": ["physics.av_switch=morris_monaghan"],
            "cd": ["physics.av_switch=cullen_dehnen"],
            "conduction": ["physics.conduction=1.0"],
            "volume": ["kernel.self_term=volume"]}


def _overrides(scheme):
    """``--set`` assignments of a scheme name with its variants, e.g. ``sph+mm``."""
    base, *variants = scheme.split("+")
    sets = [f"kernel.scheme={base}"]
    for v in variants:
        sets += VARIANTS[v]
    return sets


def _known(name, allowed):
    base, *variants = name.split("+")
    return base in allowed and all(v in VARIANTS for v in variants)


def _split(text, allowed, what):
    names = [s.strip() for s in text.split(",") if s.strip()]
    if what == "schemes":
        bad = [s for s in names if not _known(s, allowed)]
        allowed = tuple(allowed) + tuple(f"<scheme>+{v}" for v in VARIANTS)
    else:
        bad = [s for s in names if s not in allowed]
    if bad or not names:
        raise SystemExit(f"paper.py: error: --{what} {text!r}: accepted values are "
                         + ", ".join(allowed))
    return names


def _scene_args(test, scheme, quick):
    args = [a for s in _overrides(scheme) for a in ("--set", s)]
    if quick:
        args += ["--preset", "quick"]
    return args


def _resolved(test, scheme, quick):
    """The resolved scene text the run would write (to recognise a finished run)."""
    path, _ = TESTS[test]
    scene = load_scene(os.path.join(ROOT, path), "quick" if quick else None,
                       _overrides(scheme))
    return scene.to_toml()


def _finished_same(run_dir, test, scheme, quick, end_time):
    if not os.path.exists(os.path.join(run_dir, "finished")):
        return False
    try:
        with open(os.path.join(run_dir, "scene.toml")) as f:
            text = f.read()
    except OSError:
        return False
    try:
        # validated again, so that keys added to psph since that run get their defaults
        done = validate(tomllib.loads(text), run_dir).to_toml()
    except (tomllib.TOMLDecodeError, SceneError):
        return False
    if done != _resolved(test, scheme, quick):
        return False
    if end_time is not None:
        with open(os.path.join(run_dir, "finished")) as f:
            words = f.read().split()
        reached = float(words[words.index("time") + 1]) if "time" in words else -1.0
        return math.isclose(reached, end_time, rel_tol=1e-12)
    return True


def _logged_wall(run_dir):
    """The stepping time a finished run printed ("N steps in X s"), NaN if not found."""
    try:
        with open(run_dir + ".log") as f:
            for line in f:
                words = line.split()
                if len(words) > 4 and words[1:3] == ["steps", "in"]:
                    return float(words[3])
    except (OSError, ValueError):
        pass
    return float("nan")


def run_one(test, scheme, quick, ranks, runs, rerun, end_time=None):
    """Run (or reuse) one test with one scheme; returns (run_dir, status, wall seconds)."""
    path, _ = TESTS[test]
    run_dir = os.path.join(runs, f"{test}_{scheme}" + ("_quick" if quick else "")
                           + (f"_T{end_time:g}" if end_time is not None else ""))
    if not rerun and _finished_same(run_dir, test, scheme, quick, end_time):
        return run_dir, "reused", _logged_wall(run_dir)
    cmd = [sys.executable, "-m", "psph.cli", "run", os.path.join(ROOT, path), "--out", run_dir,
           "--overwrite", "--quiet", *_scene_args(test, scheme, quick)]
    if end_time is not None:
        cmd += ["--end-time", repr(end_time)]
    if ranks > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            raise SystemExit("paper.py: error: --ranks > 1 needs mpirun on the PATH")
        cmd = [mpirun, "-n", str(ranks), "--oversubscribe"] + cmd
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""),
               OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    os.makedirs(runs, exist_ok=True)
    print(f"  running {test} with {scheme}: {' '.join(cmd[cmd.index('run') + 1:])}", flush=True)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    with open(run_dir + ".log", "w") as f:
        f.write(done.stdout + done.stderr)
    if done.returncode != 0:
        last = [ln for ln in done.stderr.splitlines() if ln.strip()]
        return run_dir, "failed: " + (last[-1] if last else f"exit {done.returncode}"), wall
    return run_dir, "ran", wall


def _last_snapshot(run_dir):
    paths = freeedge.snapshot_paths(run_dir)
    if not paths:
        raise FileNotFoundError(f"no snapshot in {run_dir}")
    return paths[-1]


def shock_tube_row(test, scheme, run_dir, quick):
    from psph.io.snapshot import read_snapshot

    png = _image(f"{test}_{scheme}", quick)
    # psph compare's pieces, so that the plot's title can name the scheme
    snap = read_snapshot(_last_snapshot(run_dir))
    sol = shocktube.exact_for_snapshot(snap)
    window = shocktube.default_window(snap, sol)
    err = shocktube.l1_errors(snap, window, sol)
    shock = shocktube.shock_summary(snap, sol) or {}
    shocktube.compare_plot(snap, png, sol=sol, window=window, errors=err,
                           title=f"{test}: {TESTS[test][1]}   scheme {scheme}   "
                                 f"t = {snap.time:.6g}" + ("   (quick)" if quick else ""))
    return {"L1_density": err["density"], "L1_internal_energy": err["internal_energy"],
            "L1_pressure": err["pressure"], "L1_velocity": err["velocity"],
            "shock_offset_h": shock.get("offset_h", float("nan")), "plot": _rel(png)}


def box_row(scheme, run_dir):
    s = freeedge.box_summary(run_dir)
    return {"energy_drift": s["drift"], "relative_drift": s["relative_drift"],
            "max_abs_drift": s["max_abs_drift"], "front_start": s["front_start"],
            "front_end": s["front_end"], "top_end": s["top_end"],
            "paper_drift": PAPER_BOX_DRIFT.get(scheme.split("+")[0], float("nan"))}


def _image(name, quick):
    if quick:
        return os.path.join(RESULTS, f"paper_quick_{name}.png")
    return os.path.join(IMAGES, f"paper_{name}.png")


def _rel(path):
    return os.path.relpath(path, ROOT)


def box_plots(box_runs, quick):
    """Energy drift and front height against time for every scheme; particles at the end."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = []
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_e, ax_f = fig.subplots(1, 2)
    for scheme, run_dir in box_runs.items():
        e = freeedge.energy_history(run_dir)
        f = freeedge.front_history(run_dir)
        keep = e["time"] > 0
        ax_e.plot(e["time"][keep], e["drift"][keep], "-", lw=1.2, label=scheme)
        ax_f.plot(f["time"], f["front"], "o-", ms=3, lw=1.2, label=f"{scheme}, 99th pct")
        ax_f.plot(f["time"], f["top"], ":", lw=1, color=ax_f.lines[-1].get_color(),
                  label=f"{scheme}, highest")
    ax_e.set_xscale("log")
    ax_e.set_xlabel("time T")
    ax_e.set_ylabel(r"$E_{tot}/M - E_{tot}/M\,(0)$")
    ax_e.set_title("drift of the mean specific total energy")
    ax_e.axhline(0.0, color="0.6", lw=0.8)
    ax_e.legend(fontsize=8)
    ax_f.set_xlabel("time T")
    ax_f.set_ylabel("height of the free front y")
    ax_f.set_title("free front (gas particles' y)")
    ax_f.legend(fontsize=7)
    png = _image("box_energy_front", quick)
    fig.savefig(png, dpi=110)
    out.append(png)

    from psph.io.snapshot import read_snapshot

    # the particles at the first output after t = 0 and at the end (the paper's Fig. B4
    # shows the front at three times)
    n = len(box_runs)
    fig = Figure(figsize=(3.6 * n, 10), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(2, n, squeeze=False))
    for col, (scheme, run_dir) in enumerate(box_runs.items()):
        paths = freeedge.snapshot_paths(run_dir)
        for row, path in enumerate((paths[min(1, len(paths) - 1)], paths[-1])):
            ax = axes[row, col]
            snap = read_snapshot(path)
            fixed = np.asarray(snap["fixed"], dtype=bool)
            x, y = snap["position"][:, 0], snap["position"][:, 1]
            ax.plot(x[~fixed], y[~fixed], ",", color="tab:blue")
            ax.plot(x[fixed], y[fixed], ",", color="0.5")
            ax.axhline(freeedge.front_height(snap), color="tab:red", lw=0.8,
                       label="front (99th percentile)")
            ax.set_title(f"{scheme}, T = {snap.time:.4g}", fontsize=9)
            ax.set_xlabel("x")
            if col == 0:
                ax.set_ylabel("y")
                ax.legend(fontsize=7, loc="lower right")
    for row in range(2):
        lo = min(a.get_ylim()[0] for a in axes[row])
        hi = max(a.get_ylim()[1] for a in axes[row])
        xlo = min(a.get_xlim()[0] for a in axes[row])
        xhi = max(a.get_xlim()[1] for a in axes[row])
        for a in axes[row]:
            a.set_ylim(lo, hi)
            a.set_xlim(xlo, xhi)
    png = _image("box_particles", quick)
    fig.savefig(png, dpi=110)
    out.append(png)
    return out


def _all_box_runs(rows, box_runs):
    """This run's box directories and those of the earlier rows still on disk, in the
    order of ``SCHEMES``."""
    found = dict(box_runs)
    for r in rows:
        if r["test"] != "box" or r["scheme"] in found or str(r["status"]).startswith("failed"):
            continue
        run_dir = os.path.join(ROOT, r["run_dir"])
        if os.path.exists(os.path.join(run_dir, "statistics.csv")):
            found[r["scheme"]] = run_dir
    rank = {s: i for i, s in enumerate(SCHEMES)}
    return dict(sorted(found.items(),
                       key=lambda kv: (rank.get(kv[0].split("+")[0], len(rank)), kv[0])))


def write_box_history(box_runs, quick):
    path = os.path.join(RESULTS, "paper" + ("_quick" if quick else "") + "_box_history.csv")
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scheme", "kind", "time", "value"])
        for scheme, run_dir in box_runs.items():
            e = freeedge.energy_history(run_dir)
            for t, d in zip(e["time"], e["drift"]):
                w.writerow([scheme, "energy_drift", repr(float(t)), repr(float(d))])
            fr = freeedge.front_history(run_dir)
            for t, y, top in zip(fr["time"], fr["front"], fr["top"]):
                w.writerow([scheme, "front_p99", repr(float(t)), repr(float(y))])
                w.writerow([scheme, "front_top", repr(float(t)), repr(float(top))])
    return path


def _fmt(v):
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def _paper(v):
    return f"~{v:.0e}" if isinstance(v, float) and v == v else ""


def _numbers(row):
    """A csv row's numeric fields as floats (the rows kept from an earlier run)."""
    out = dict(row)
    for k, v in row.items():
        if k not in ("test", "scheme", "status", "run_dir", "plot"):
            try:
                out[k] = float(v) if v != "" else float("nan")
            except ValueError:
                pass
    return out


def table(rows, quick):
    lines = [f"psph: the paper's tests, every scheme ({'quick presets' if quick else 'full scenes'})",
             f"host {platform.node()}, {os.cpu_count()} cores, load average "
             f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}", ""]
    tubes = [r for r in rows if r["test"] in SHOCK_TUBES]
    if tubes:
        lines += ["Shock tubes: L1 errors against the exact solution (psph compare); paper: plots only",
                  f"{'test':7s} {'scheme':14s} {'L1 rho':>10s} {'L1 u':>10s} {'L1 p':>10s} "
                  f"{'L1 v':>10s} {'shock/h':>8s}  status"]
        for r in tubes:
            lines.append(f"{r['test']:7s} {r['scheme']:14s} {_fmt(r.get('L1_density', float('nan'))):>10s} "
                         f"{_fmt(r.get('L1_internal_energy', float('nan'))):>10s} "
                         f"{_fmt(r.get('L1_pressure', float('nan'))):>10s} "
                         f"{_fmt(r.get('L1_velocity', float('nan'))):>10s} "
                         f"{_fmt(r.get('shock_offset_h', float('nan'))):>8s}  {r['status']}")
        lines.append("")
    boxes = [r for r in rows if r["test"] == "box"]
    if boxes:
        lines += ["Free-edge box: drift of the mean specific total energy E_tot/M (E0/M = 1.9188e-5)",
                  f"{'scheme':14s} {'T end':>8s} {'drift':>11s} {'drift/E0':>10s} {'max|drift|':>11s} "
                  f"{'paper':>7s} {'front end':>9s} {'highest':>8s}  status"]
        for r in boxes:
            lines.append(f"{r['scheme']:14s} {_fmt(r.get('end_time', float('nan'))):>8s} "
                         f"{_fmt(r.get('energy_drift', float('nan'))):>11s} "
                         f"{_fmt(r.get('relative_drift', float('nan'))):>10s} "
                         f"{_fmt(r.get('max_abs_drift', float('nan'))):>11s} "
                         f"{_paper(r.get('paper_drift')):>7s} "
                         f"{_fmt(r.get('front_end', float('nan'))):>9s} "
                         f"{_fmt(r.get('top_end', float('nan'))):>8s}  {r['status']}")
    return "\n".join(lines) + "\n"


def main(argv=None):
    args = _parser().parse_args(argv)
    schemes = _split(args.schemes, tuple(SCHEMES), "schemes")
    tests = _split(args.tests, tuple(TESTS), "tests")
    os.makedirs(RESULTS, exist_ok=True)
    os.makedirs(IMAGES, exist_ok=True)
    rows, box_runs = [], {}
    for test in tests:
        print(f"{test}: {TESTS[test][1]} ({TESTS[test][0]})", flush=True)
        for scheme in schemes:
            end = args.end_time if test == "box" else None
            run_dir, status, wall = run_one(test, scheme, args.quick, args.ranks, args.runs,
                                            args.rerun, end)
            row = {"test": test, "scheme": scheme, "status": status, "wall_s": wall,
                   "run_dir": _rel(run_dir)}
            if not status.startswith("failed"):
                stats = freeedge.energy_history(run_dir)
                row["end_time"] = float(stats["time"][-1])
                with open(os.path.join(run_dir, "statistics.csv")) as f:
                    row["steps"] = int(f.readlines()[-1].split(",")[0])
                if test in SHOCK_TUBES:
                    row.update(shock_tube_row(test, scheme, run_dir, args.quick))
                else:
                    row.update(box_row(scheme, run_dir))
                    box_runs[scheme] = run_dir
            rows.append(row)
            print(f"    {scheme:14s} {status}" + (f" ({wall:.0f} s)" if wall == wall else ""),
                  flush=True)
    suffix = "_quick" if args.quick else ""
    csv_path = os.path.join(RESULTS, f"paper{suffix}.csv")
    # a run of some tests only keeps the other tests' rows of an earlier run
    old = []
    if os.path.exists(csv_path):
        new = {(x["test"], x["scheme"]) for x in rows}
        with open(csv_path, newline="") as f:
            old = [_numbers(r) for r in csv.DictReader(f) if (r["test"], r["scheme"]) not in new]
    order = {t: i for i, t in enumerate(TESTS)}
    rows = sorted(old + rows, key=lambda r: order.get(r["test"], len(order)))
    if box_runs:
        # the box plots and history show every scheme whose box run is on disk, the
        # earlier runs' as well as this one's (a run of one scheme must not drop the others)
        box_runs = _all_box_runs(rows, box_runs)
        for png in box_plots(box_runs, args.quick):
            print(f"plot {_rel(png)}")
        print(f"history {_rel(write_box_history(box_runs, args.quick))}")
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({c: (repr(r[c]) if isinstance(r.get(c), float) else r.get(c, ""))
                        for c in COLUMNS})
    text = table(rows, args.quick)
    with open(os.path.join(RESULTS, f"paper{suffix}.txt"), "w") as f:
        f.write(text)
    print("\n" + text)
    print(f"wrote {_rel(csv_path)} and {_rel(os.path.join(RESULTS, f'paper{suffix}.txt'))}")
    return 0 if all(not r["status"].startswith("failed") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
