"""Speed against accuracy (``psph bench tradeoff``): error figures against cost, per setting.

One point per (kernel, cutoff l, h / dx): l only for the Gaussian and GASPHER
(the compact kernels have a fixed support: cubic and Wendland 2 h, quintic
3 h).  ``gasper`` is the scheme of that name (GASPHER, volume self term),
``gasper_paper`` GASPHER as the paper prints it (j = i excluded, eq. 8's 1D
factor).  The neighbour cap is "none" on every row: the sweep does not run the cap
mode (``[kernel] neighbour_cap``, the paper's section 5.3; docs/method.md measures it).

Error figures, each from psph's own analysis code:

* ``sod_l1_rho``: L1(rho) of the Sod tube jobs/sod_a.toml (2001 particles,
  t = 23) against the exact solution, as ``psph compare`` reports it
  (:func:`psph.analysis.shocktube.l1_errors`, its default window);
* ``wave_1d``, ``wave_3d``: c_eff / c of a linear standing sound wave
  (:func:`psph.analysis.waves.linear_wave_speed`), 1D with 100 particles per
  wavelength, 3D a plane wave on a periodic 20^3 lattice (20 per wavelength);
* ``bias_1d``, ``bias_3d``: rho / rho_true - 1 of summation density on a
  perfect periodic lattice (every particle alike), divided by the kernel's
  weight as in :mod:`psph.density_check`.

Cost, from :func:`psph.bench_step.measure_step` (the ``psph bench step``
scene: 3D jittered periodic lattice of 20^3 particles, hydro + Monaghan AV,
fixed h), each point in a fresh process: the median over the timed steps of
the thread's CPU time per particle, the mean neighbours per particle and the
peak memory per particle.

The 3D figures need the support inside half the 20^3 box: points whose support
exceeds :data:`MAX_SUPPORT_3D` spacings (more than ~3000 neighbours) leave
their 3D columns empty and say so in ``note``.
"""
from __future__ import annotations

import csv
import math
import os
import statistics
import sys
import time

import numpy as np

#: the tradeoff's kernel names -> the [kernel] keys they set
VARIANTS = {
    "cubic": {"type": "cubic", "self_term": "auto", "normalisation": "unit"},
    "quintic": {"type": "quintic", "self_term": "auto", "normalisation": "unit"},
    "wendland_c2": {"type": "wendland_c2", "self_term": "auto", "normalisation": "unit"},
    "wendland_c4": {"type": "wendland_c4", "self_term": "auto", "normalisation": "unit"},
    "gaussian": {"type": "gaussian", "self_term": "auto", "normalisation": "unit"},
    "gasper": {"type": "gasper", "self_term": "volume", "normalisation": "unit"},
    "gasper_paper": {"type": "gasper", "self_term": "exclude", "normalisation": "printed"},
}
#: the kernels truncated at l h (the others ignore the cutoff)
TRUNCATED = ("gaussian", "gasper", "gasper_paper")
CUTOFFS = (2.0, 3.0, 4.0, 6.0, 8.0, 10.0)
H_OVER_DX = (1.0, 1.5, 2.0, 3.0)
#: neighbour caps ([kernel] neighbour_cap, docs/method.md): 0 = none, the default sweep
CAPS = (0,)
#: the free-edge box (jobs/freeedge_box.toml, quick: 25 x 25 to T = 2000) only where the
#: support (in spacings) stays at most this: 2D pairs grow as its square
MAX_SUPPORT_BOX = {False: 6.0, True: 3.0}
BOX_SCENE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                         "jobs", "freeedge_box.toml")

#: problem sizes: full and --quick
SIZES = {
    False: {"sod_preset": None, "wave_n_1d": 100, "lattice_3d": 20, "cost_steps": 5},
    True: {"sod_preset": "quick", "wave_n_1d": 40, "lattice_3d": 8, "cost_steps": 2},
}
#: 3D figures only where the support (l h or the compact support, in spacings)
#: stays inside half the 3D lattice minus one spacing
MAX_SUPPORT_3D = {False: 9.0, True: 3.0}
#: the lattice figures (waves, bias) of the truncated kernels use h = LATTICE_NUDGE
#: ratio dx: at h = dx, 1.5 dx, ... l h falls on a lattice shell, and neighbours
#: exactly at the support would cross it as the wave moves them, each crossing a
#: density jump of m W(l h) (6 % of the wave's at l = 2, h = dx) that swamps
#: the linear signal; 1 % inside keeps the shell out by far more than the wave's
#: displacement (1e-3 dx)
LATTICE_NUDGE = 0.99
#: a Sod run that needs more steps than this (5x the h = dx run's) is reported as failed
SOD_MAX_STEPS = 20000
SOD_SCENE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                         "jobs", "sod_a.toml")

COLUMNS = ["kernel", "type", "self_term", "normalisation", "cutoff_l", "support_h", "h_over_dx",
           "support_dx", "neighbour_cap", "sod_l1_rho", "sod_steps", "sod_cpu_s_per_particle_step",
           "wave_1d", "wave_3d", "bias_1d", "bias_3d", "box_drift", "cost_s_per_particle_step",
           "neighbours_per_particle", "bytes_per_particle", "cost_n", "cost_steps",
           "load_1min", "point_cpu_s", "note", "command"]


class TradeoffError(ValueError):
    """A bad argument of ``psph bench tradeoff``: the message names it and the fix."""


def points(kernels=None, cutoffs=None, ratios=None, caps=None):
    """The (kernel, cutoff or None, h/dx, neighbour cap) points of a sweep, checked.

    Raises
    ------
    TradeoffError
        An unknown kernel name (the message lists the accepted ones), a
        cutoff or h/dx that is not a positive finite number, or a cap that is
        not a whole number >= 0.
    """
    kernels = list(VARIANTS) if kernels is None else list(kernels)
    cutoffs = CUTOFFS if cutoffs is None else tuple(cutoffs)
    ratios = H_OVER_DX if ratios is None else tuple(ratios)
    caps = CAPS if caps is None else tuple(caps)
    for c in caps:
        if isinstance(c, bool) or not isinstance(c, int) or c < 0:
            raise TradeoffError(f"--caps: {c!r} is not a neighbour count (0 = no cap)")
    for k in kernels:
        if k not in VARIANTS:
            raise TradeoffError(f"--kernels: unknown kernel {k!r}; accepted: "
                                + ", ".join(VARIANTS))
    for flag, values in (("--cutoffs", cutoffs), ("--h-over-dx", ratios)):
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise TradeoffError(f"{flag}: {v!r} is not a positive number")
    if not kernels or not ratios or (not cutoffs and any(k in TRUNCATED for k in kernels)):
        raise TradeoffError("an empty --kernels, --cutoffs or --h-over-dx list: give at "
                            "least one value each")
    out = []
    for k in kernels:
        for l in (cutoffs if k in TRUNCATED else (None,)):
            for r in ratios:
                for c in (caps or (0,)):
                    out.append((k, None if l is None else float(l), float(r), int(c)))
    return out


def support_h(kernel: str, cutoff) -> float:
    from psph.kernels import get_kernel
    v = VARIANTS[kernel]
    return get_kernel(v["type"], 1, 4.0 if cutoff is None else cutoff).support


def _kernel_table(kernel, cutoff, h, cap=0):
    return {**VARIANTS[kernel], "h": h, "cutoff": 4.0 if cutoff is None else cutoff,
            "neighbour_cap": int(cap)}


# -- error figures -----------------------------------------------------------

def sod_error(kernel, cutoff, ratio, preset=None, cap=0):
    """L1(rho) of jobs/sod_a.toml with this kernel at h = ratio dx; (L1, steps, CPU s / particle-step).

    The walls are at least as thick as the support (as in benchmarks/accuracy_sod.py).
    """
    import tempfile

    from psph.analysis.shocktube import l1_errors
    from psph.io.snapshot import read_snapshot
    from psph.run import run_scene
    from psph.scene import load_scene

    base = load_scene(SOD_SCENE, preset)
    n = base.setup.n_particles
    dx = (base.setup.x_max - base.setup.x_min) / (n - 1)
    n_fixed = max(5, int(math.ceil(support_h(kernel, cutoff) * ratio)) + 1)
    sets = [f"kernel.{key}={value!r}" if not isinstance(value, str) else f"kernel.{key}={value}"
            for key, value in _kernel_table(kernel, cutoff, ratio * dx, cap).items()]
    scene = load_scene(SOD_SCENE, preset, sets + [f"setup.n_fixed={n_fixed}"])
    with tempfile.TemporaryDirectory() as tmp:
        c0 = time.thread_time()
        summary = run_scene(scene, tmp, steps=SOD_MAX_STEPS, progress=False, overwrite=True)
        cpu = time.thread_time() - c0
        if summary.time < scene.scene.end_time * (1 - 1e-12):
            raise RuntimeError(f"stopped at t = {summary.time:.4g} after {summary.steps} steps "
                               f"(the cap), before the end time {scene.scene.end_time:g}")
        err = l1_errors(read_snapshot(summary.snapshots[-1]))
    return err["density"], summary.steps, cpu / (n * max(summary.steps, 1))


def lattice_ratio(kernel, ratio):
    """h / dx of the lattice figures: ``ratio``, LATTICE_NUDGE ratio for truncated kernels."""
    return ratio * LATTICE_NUDGE if kernel in TRUNCATED else ratio


def lattice_bias(kernel, cutoff, ratio, dim, k=None, cap=0):
    """rho / rho_true - 1 of summation density on a perfect periodic lattice, h =
    lattice_ratio(kernel, ratio) dx.

    Every particle of the lattice has the same neighbourhood; the mean over them
    is returned.  ``k`` particles per axis (default: the support twice over plus
    two spacings, at least 64 in 1D and 12 in 2D/3D).
    """
    from psph.density_check import kernel_weight
    from psph.scene import resolve
    from psph.simulation import Simulation

    s = support_h(kernel, cutoff) * ratio
    if k is None:
        k = max({1: 64, 2: 12, 3: 12}[dim], int(math.ceil(2 * s)) + 2)
    scene = resolve({
        "scene": {"name": "tradeoff_bias", "dimension": dim, "end_time": 1.0},
        "kernel": _kernel_table(kernel, cutoff, lattice_ratio(kernel, ratio) / k, cap),
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": k, "rho": 1.0},
    }, "psph bench tradeoff")
    sim = Simulation(scene)
    return float(np.mean(sim.store["density"]) / kernel_weight(scene)) - 1.0


def wave_speed(kernel, cutoff, ratio, dim, n, cap=0):
    """c_eff / c of the linear standing wave (psph.analysis.waves), n particles per wavelength,
    h = lattice_ratio(kernel, ratio) dx."""
    from psph.analysis.waves import linear_wave_speed

    v = VARIANTS[kernel]
    return linear_wave_speed(v["type"], lattice_ratio(kernel, ratio), n=n, self_term=v["self_term"],
                             cutoff=4.0 if cutoff is None else cutoff, dim=dim,
                             normalisation=v["normalisation"], neighbour_cap=cap)


def box_drift(kernel, cutoff, ratio, cap=0):
    """The quick free-edge box (jobs/freeedge_box.toml, 25 x 25 to T = 2000) at h = ratio dx:
    the drift of the mean specific total energy E_tot / M at the end (absolute).

    The walls get enough rows to hold the support (2 at h = dx, as in the paper).
    """
    import tempfile

    from psph.analysis.freeedge import box_summary
    from psph.run import run_scene
    from psph.scene import load_scene

    base = load_scene(BOX_SCENE, "quick")
    rows = max(base.setup.wall_rows, int(math.ceil(support_h(kernel, cutoff) * ratio)))
    sets = [f"kernel.{key}={value!r}" if not isinstance(value, str) else f"kernel.{key}={value}"
            for key, value in _kernel_table(kernel, cutoff, ratio * base.setup.spacing,
                                            cap).items()]
    # the scheme first: a layer naming a scheme drops the scheme keys set before it
    scene = load_scene(BOX_SCENE, "quick", ["kernel.scheme=none"] + sets
                       + [f"setup.wall_rows={rows}"])
    with tempfile.TemporaryDirectory() as tmp:
        run_scene(scene, tmp, progress=False, overwrite=True)
        return box_summary(tmp)["drift"]


def step_cost(kernel, cutoff, ratio, k, steps, isolate=True, cap=0):
    """Cost of the ``psph bench step`` scene (3D, k^3 particles) at h = ratio dx: the record
    of :func:`psph.bench_step.measure_step` (median thread CPU time of ``steps`` steps).

    ``isolate`` runs it in a fresh Python process: in one process that has run
    other points, the heap's freed blocks are reused and the peak RSS above the
    baseline (the memory figure) reads near zero for the small supports.
    """
    if isolate:
        import json
        import subprocess

        code = ("import json, sys; from psph.bench_tradeoff import step_cost; "
                f"r = step_cost({kernel!r}, {cutoff!r}, {ratio!r}, {k!r}, {steps!r}, False, "
                f"{int(cap)!r}); "
                "r.pop('per_step'); print(json.dumps(r))")
        env = dict(os.environ)
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in
                                                       env.get("PYTHONPATH", "").split(os.pathsep) if p])
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=env)
        if done.returncode != 0:
            raise RuntimeError("the cost process failed: "
                               + (done.stderr.strip().splitlines() or ["no message"])[-1])
        return json.loads(done.stdout.strip().splitlines()[-1])
    from psph.bench import _UNIT_BALL
    from psph.bench_step import measure_step, step_scene
    from psph.scene import resolve

    v = VARIANTS[kernel]
    s = support_h(kernel, cutoff) * ratio
    scene = step_scene(3, k**3, v["type"], 4.0 if cutoff is None else cutoff,
                       neighbours=_UNIT_BALL[3] * s**3)
    d = scene.to_dict()
    d["kernel"]["self_term"] = v["self_term"]
    d["kernel"]["normalisation"] = v["normalisation"]
    d["kernel"]["neighbour_cap"] = int(cap)
    record, _ = measure_step(resolve(d, scene.source), steps)
    return record


def point_command(kernel, cutoff, ratio, quick=False, cap=0) -> str:
    """The one command that reproduces one point (its row in a fresh CSV)."""
    parts = ["psph bench tradeoff", "--quick" if quick else None, f"--kernels {kernel}",
             None if cutoff is None else f"--cutoffs {cutoff:g}", f"--h-over-dx {ratio:g}",
             f"--caps {cap}" if cap else None, "--out DIR"]
    return " ".join(p for p in parts if p)


def measure_point(kernel, cutoff, ratio, quick=False, cap=0) -> dict:
    """Every error figure and the cost of one point; a figure that fails is NaN and says why."""
    from psph.scene import SceneError
    from psph.simulation import SimulationError

    size = SIZES[quick]
    s_h = support_h(kernel, cutoff)
    v = VARIANTS[kernel]
    row = {"kernel": kernel, "type": v["type"], "self_term": v["self_term"],
           "normalisation": v["normalisation"], "cutoff_l": "" if cutoff is None else cutoff,
           "support_h": s_h, "h_over_dx": ratio, "support_dx": s_h * ratio,
           "neighbour_cap": str(cap) if cap else "none",
           "command": point_command(kernel, cutoff, ratio, quick, cap)}
    notes = []
    c0 = time.thread_time()

    def attempt(name, fn):
        try:
            return fn()
        except (SceneError, SimulationError, RuntimeError, ValueError) as exc:
            notes.append(f"{name}: {type(exc).__name__}: {str(exc).splitlines()[0][:120]}")
            return None

    sod = attempt("sod", lambda: sod_error(kernel, cutoff, ratio, size["sod_preset"], cap))
    row["sod_l1_rho"], row["sod_steps"], row["sod_cpu_s_per_particle_step"] = (
        sod if sod is not None else (math.nan, "", math.nan))
    w1 = attempt("wave_1d", lambda: wave_speed(kernel, cutoff, ratio, 1, size["wave_n_1d"],
                                                cap))
    row["wave_1d"] = math.nan if w1 is None else w1
    b1 = attempt("bias_1d", lambda: lattice_bias(kernel, cutoff, ratio, 1, cap=cap))
    row["bias_1d"] = math.nan if b1 is None else b1
    if s_h * ratio > MAX_SUPPORT_BOX[quick]:
        row["box_drift"] = math.nan
        notes.append(f"box not run: support {s_h * ratio:g} dx > {MAX_SUPPORT_BOX[quick]:g} dx")
    else:
        drift = attempt("box", lambda: box_drift(kernel, cutoff, ratio, cap))
        row["box_drift"] = math.nan if drift is None else drift
    k3 = size["lattice_3d"]
    for key in ("wave_3d", "bias_3d", "cost_s_per_particle_step", "neighbours_per_particle",
                "bytes_per_particle", "cost_n", "cost_steps"):
        row[key] = math.nan if key not in ("cost_n", "cost_steps") else ""
    if s_h * ratio > MAX_SUPPORT_3D[quick]:
        notes.append(f"3D not run: support {s_h * ratio:g} dx > {MAX_SUPPORT_3D[quick]:g} dx "
                     f"(the {k3}^3 lattice would need to grow)")
    else:
        if cap:
            # on the perfect lattice a cap inside a neighbour shell (K = 40 in the sc
            # lattice's shell of 24 from 33 to 56) makes the pair set jump as the wave
            # moves the particles: measured c_eff / c = 32.9 at K = 40, 6.46 at 60, and
            # 0.959 / 0.964 at the shell closures 56 / 80 (gasper l = 3, h = dx, 8^3)
            w3 = None
            notes.append("wave_3d not run with a cap (perfect-lattice shell ties)")
        else:
            w3 = attempt("wave_3d", lambda: wave_speed(kernel, cutoff, ratio, 3, k3, cap))
        row["wave_3d"] = math.nan if w3 is None else w3
        b3 = attempt("bias_3d", lambda: lattice_bias(kernel, cutoff, ratio, 3, k3, cap))
        row["bias_3d"] = math.nan if b3 is None else b3
        rec = attempt("cost", lambda: step_cost(kernel, cutoff, ratio, k3, size["cost_steps"],
                                                cap=cap))
        if rec is not None:
            row["cost_s_per_particle_step"] = rec["median_step_cpu_s"] / rec["n_particles"]
            row["neighbours_per_particle"] = rec["mean_neighbours"]
            row["bytes_per_particle"] = rec["peak_bytes_per_particle"]
            row["cost_n"], row["cost_steps"] = rec["n_particles"], rec["steps"]
    row["load_1min"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    row["point_cpu_s"] = time.thread_time() - c0
    row["note"] = "; ".join(notes)
    return row


# -- the sweep ---------------------------------------------------------------

def _fmt(v):
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def read_rows(path):
    """Rows of a tradeoff CSV (comment lines skipped), numbers as floats (NaN for empty)."""
    with open(path) as f:
        lines = [line for line in f if not line.startswith("#")]
    rows = []
    for r in csv.DictReader(lines):
        for key, value in r.items():
            if key in ("kernel", "type", "self_term", "normalisation", "neighbour_cap", "note",
                       "command"):
                continue
            try:
                r[key] = float(value) if value != "" else math.nan
            except ValueError:
                pass
        rows.append(r)
    return rows


def run_tradeoff(kernels=None, cutoffs=None, ratios=None, quick=False,
                 out_dir="benchmarks/results", img_dir=None, command=None, echo=print,
                 caps=None, stem=None):
    """Measure every point, append each row to ``tradeoff[_quick].csv`` as it comes, write
    the sidecar ``.txt`` (machine, date, load, command) and the Pareto plots.

    Returns
    -------
    (str, list of dict)
        The CSV path and its rows.
    """
    from psph.bench import machine_info

    pts = points(kernels, cutoffs, ratios, caps)
    os.makedirs(out_dir, exist_ok=True)
    stem = stem or ("tradeoff_quick" if quick else "tradeoff")
    csv_path = os.path.join(out_dir, stem + ".csv")
    txt_path = os.path.join(out_dir, stem + ".txt")
    command = command or " ".join(["psph"] + sys.argv[1:])
    machine = machine_info()
    head = [f"psph bench tradeoff: {len(pts)} points ({'quick' if quick else 'full'} sizes)",
            f"command: {command}",
            f"date: {machine['date']}",
            f"machine: {machine['cpu_model']}, {machine['cores']} cores, {machine['platform']}",
            f"python {machine['python']}, numpy {machine['numpy']}, numba {machine['numba']}",
            f"load average at start: {machine['load_average']}",
            "cost: 3D psph bench step scene, median thread CPU time per particle-step; "
            "neighbour caps: " + ", ".join(str(c) if c else "none"
                                           for c in sorted({p[3] for p in pts}))]
    with open(txt_path, "w") as f:
        f.write("\n".join(head) + "\n")
    rows = []
    t0 = time.perf_counter()
    with open(csv_path, "w", newline="") as f:
        f.write("".join(f"# {line}\n" for line in head))
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for i, (k, l, r, c) in enumerate(pts):
            row = measure_point(k, l, r, quick, c)
            rows.append(row)
            w.writerow([_fmt(row[c]) for c in COLUMNS])
            f.flush()
            echo(format_row(row, i + 1, len(pts)))
    end = [f"load average at end: {list(os.getloadavg()) if hasattr(os, 'getloadavg') else None}",
           f"wall time: {time.perf_counter() - t0:.0f} s"]
    with open(txt_path, "a") as f:
        f.write("\n".join(end) + "\n")
    echo(f"wrote {csv_path}, {txt_path}")
    if img_dir is not None:
        for path in pareto_plots(read_rows(csv_path), img_dir, stem):
            echo(f"wrote {path}")
    return csv_path, rows


def format_row(row, i, n) -> str:
    l = f"l={row['cutoff_l']:g}" if row["cutoff_l"] != "" else "    "
    cap = f"cap {row['neighbour_cap']} " if row["neighbour_cap"] != "none" else ""
    return (f"[{i}/{n}] {row['kernel']:12s} {l:5s} h/dx={row['h_over_dx']:<4g} {cap}"
            f"sod {_fmt(row['sod_l1_rho']):>9s}  c1 {_fmt(row['wave_1d']):>8s}  "
            f"c3 {_fmt(row['wave_3d']):>8s}  bias3 {_fmt(row['bias_3d']):>10s}  "
            f"box {_fmt(row['box_drift']):>10s}  "
            f"cost {_fmt(row['cost_s_per_particle_step']):>9s} s  "
            f"nb {_fmt(row['neighbours_per_particle']):>7s}  {row['point_cpu_s']:.0f} s cpu"
            + (f"  [{row['note']}]" if row["note"] else ""))


# -- Pareto plots ------------------------------------------------------------

#: figure -> (column, how the error is read from it, axis label)
FIGURES = {
    "sod": ("sod_l1_rho", lambda v: v, "Sod L1(rho), 1D, 2001 particles"),
    "wave1d": ("wave_1d", lambda v: abs(v - 1.0), "|c_eff / c - 1|, 1D standing wave"),
    "wave3d": ("wave_3d", lambda v: abs(v - 1.0), "|c_eff / c - 1|, 3D plane wave, 20^3"),
    "bias3d": ("bias_3d", lambda v: abs(v), "|rho / rho_true - 1|, 3D perfect lattice"),
}


def pareto_front(cost, err):
    """Indices of the points no other point beats on both cost and error, by cost."""
    order = sorted(range(len(cost)), key=lambda i: (cost[i], err[i]))
    front, best = [], math.inf
    for i in order:
        if err[i] < best:
            front.append(i)
            best = err[i]
    return front


def pareto_plots(rows, img_dir, stem="tradeoff"):
    """One PNG per error figure: error against 3D cost, the front joined and labelled."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(img_dir, exist_ok=True)
    colours = dict(zip(VARIANTS, plt.get_cmap("tab10").colors))
    markers = {1.0: "o", 1.5: "s", 2.0: "^", 3.0: "D"}
    paths = []
    for name, (column, error, label) in FIGURES.items():
        use = [r for r in rows if math.isfinite(r[column])
               and math.isfinite(r["cost_s_per_particle_step"])]
        if not use:
            continue
        cost = [r["cost_s_per_particle_step"] for r in use]
        err = [max(error(r[column]), 1e-16) for r in use]
        fig, ax = plt.subplots(figsize=(8, 5.5))
        for r, c, e in zip(use, cost, err):
            ax.scatter(c, e, color=colours.get(r["kernel"], "k"),
                       marker=markers.get(r["h_over_dx"], "x"), s=28, alpha=0.8)
        front = pareto_front(cost, err)
        ax.step([cost[i] for i in front], [err[i] for i in front], where="post", color="k",
                lw=1, alpha=0.6)
        for n, i in enumerate(front):
            r = use[i]
            l = f" l={r['cutoff_l']:g}" if math.isfinite(r["cutoff_l"]) else ""
            # alternate above / below: neighbouring front points are often close
            ax.annotate(f"{r['kernel']}{l} h={r['h_over_dx']:g}dx", (cost[i], err[i]),
                        fontsize=7, xytext=(5, 4 if n % 2 == 0 else -11),
                        textcoords="offset points")
            ax.scatter(cost[i], err[i], facecolor="none", edgecolor="k", s=90, lw=1)
        for k, c in colours.items():
            if any(r["kernel"] == k for r in use):
                ax.scatter([], [], color=c, label=k)
        for ratio, m in markers.items():
            ax.scatter([], [], color="grey", marker=m, label=f"h = {ratio:g} dx")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cost: thread CPU s per particle-step (3D, hydro + AV, median)")
        ax.set_ylabel(label)
        ax.set_title(f"{label}: Pareto front (circled, joined)", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        path = os.path.join(img_dir, f"{stem}_{name}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


# -- tables for docs/tradeoff.md ---------------------------------------------

def _g(v, digits=3):
    return "" if not isinstance(v, float) or math.isnan(v) else f"{v:.{digits}g}"


def _label(r):
    l = f", l = {r['cutoff_l']:g}" if math.isfinite(r["cutoff_l"]) else ""
    return f"{r['kernel']}{l}, h = {r['h_over_dx']:g} dx"


def markdown_table(rows) -> str:
    """Every row of a tradeoff CSV as a Markdown table (errors signed, as measured)."""
    out = ["| kernel | l | h/dx | support (dx) | neighbours (3D) | cost (us / particle-step) "
           "| bytes / particle | Sod L1(rho) | c/c0 - 1 (1D) | c/c0 - 1 (3D) | bias (1D) "
           "| bias (3D) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cost = r["cost_s_per_particle_step"]
        out.append("| " + " | ".join([
            r["kernel"], _g(r["cutoff_l"]), _g(r["h_over_dx"]), _g(r["support_dx"]),
            _g(r["neighbours_per_particle"], 4), _g(cost * 1e6 if math.isfinite(cost) else cost),
            _g(r["bytes_per_particle"], 4), _g(r["sod_l1_rho"]), _g(r["wave_1d"] - 1.0, 2),
            _g(r["wave_3d"] - 1.0, 2), _g(r["bias_1d"], 2), _g(r["bias_3d"], 2)]) + " |")
    return "\n".join(out)


def front_table(rows) -> str:
    """Each figure's Pareto front (error against 3D cost), cheapest first."""
    out = []
    for name, (column, error, label) in FIGURES.items():
        use = [r for r in rows if math.isfinite(r[column])
               and math.isfinite(r["cost_s_per_particle_step"])]
        cost = [r["cost_s_per_particle_step"] for r in use]
        err = [error(r[column]) for r in use]
        out.append(f"{label}:")
        for i in pareto_front(cost, err):
            out.append(f"  {_label(use[i]):34s} cost {cost[i] * 1e6:7.3g} us  error {err[i]:.3g}")
    return "\n".join(out)
