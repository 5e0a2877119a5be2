"""Cost growth with N (``psph bench scaling``): time per step and memory per particle.

For each kernel and particle number N (default 1e4, 3e4, 1e5, 3e5, 1e6; the
3D lattice takes the nearest cube, k = round(N^(1/3)) per axis) the
``psph bench step`` scene (:func:`psph.bench_step.step_scene`: jittered
periodic lattice, hydro + Monaghan AV, fixed h for about 100 neighbours) is
measured by :func:`psph.bench_step.measure_step` in a fresh Python process, so
that every point's peak memory is its own:

* CPU seconds per step: the median over the timed steps of the thread's CPU
  time of one :meth:`~psph.simulation.Simulation.step` (the loops are serial
  numba functions, so the thread's CPU time is the step's); the wall clock
  beside it;
* bytes per particle: (peak RSS from building the simulation to the last step
  - RSS before it was built) / N.  The RSS before is the interpreter, numpy,
  numba and the compiled loops (about 190 MiB); the peak counts everything the
  process touched, numba's own buffers inside the loops and the set-up's
  temporaries included.

The exponent a of ``t = c N^a`` is fitted by least squares on log t against
log N (:func:`fit_power_law`) over the per-N medians of the repeats.
:func:`memory_inventory` says where the memory of the largest point goes
(tracemalloc snapshot of the live arrays at the entry of the force loop, the
peaks of the set-up and of a step).  Results: ``step_scaling[_quick].csv``
(one row per run), a sidecar ``.txt`` (machine, load, command, table, fits,
inventory) and a log-log plot.
"""
from __future__ import annotations

import csv
import json
import math
import os
import statistics
import sys
import time

import numpy as np

from psph.bench import CUTOFF

#: particle numbers of the full run and of ``--quick``
SIZES = (10_000, 30_000, 100_000, 300_000, 1_000_000)
QUICK_SIZES = (10_000, 30_000, 100_000)
KERNELS = ("gasper", "cubic")
#: steps timed per run (after the warm-up step), and runs per point
STEPS = 7
REPEATS = 1
#: psph's scaling targets: a <= A_MAX, bytes per particle at the largest N <= BYTES_MAX
A_MAX = 1.1
BYTES_MAX = 1024

COLUMNS = ["kernel", "cutoff_l", "n_target", "n_particles", "n_per_axis", "h_over_dx",
           "mean_neighbours", "repeat", "steps", "cpu_s_per_step", "cpu_s_per_step_min",
           "cpu_s_per_step_max", "wall_s_per_step", "updates_per_cpu_s", "updates_per_wall_s",
           "outside_loops_share", "setup_s", "peak_rss_mib", "baseline_rss_mib",
           "bytes_per_particle", "load_before", "load_after"]
_TEXT = ("kernel",)


class ScalingError(ValueError):
    """A bad argument of ``psph bench scaling``; the message names it and the fix."""


def lattice_side(n: int) -> int:
    """Particles per axis k of the 3D lattice whose k^3 is nearest ``n`` (10 000 -> 22)."""
    k = max(1, int(round(n ** (1.0 / 3.0))))
    return min((c for c in (k - 1, k, k + 1) if c >= 1), key=lambda c: (abs(c**3 - n), c))


def fit_power_law(n, t):
    """Least-squares fit of ``t = c n^a`` on log t against log n: (a, c).

    Raises
    ------
    ValueError
        Fewer than two distinct n, or a value that is not positive and finite.
    """
    n = np.asarray(n, dtype=float)
    t = np.asarray(t, dtype=float)
    if n.shape != t.shape or n.ndim != 1:
        raise ValueError(f"fit_power_law: n and t must be 1-D of one length, got {n.shape} "
                         f"and {t.shape}")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(t)) and np.all(n > 0)
            and np.all(t > 0)):
        raise ValueError("fit_power_law: every n and t must be positive and finite "
                         "(a log-log fit)")
    if np.unique(n).size < 2:
        raise ValueError("fit_power_law: needs at least two distinct n")
    x, y = np.log(n), np.log(t)
    a, b = np.polyfit(x, y, 1)
    return float(a), float(math.exp(b))


def check_arguments(kernels, sizes, steps, repeats, neighbours=None, cutoff=CUTOFF):
    """Every bad argument before any run: the kernels, the sizes (each must hold the support
    inside half the box), steps and repeats >= 1."""
    from psph.bench_step import step_scene
    from psph.kernels import KERNELS as REGISTRY
    from psph.scene import SceneError

    for k in kernels:
        if k not in REGISTRY:
            raise ScalingError(f"--kernels {k!r}: accepted values are "
                               + ", ".join(map(repr, REGISTRY)))
    if not sizes:
        raise ScalingError("--sizes: give at least one particle number")
    if len(set(lattice_side(n) for n in sizes)) < 2:
        raise ScalingError(f"--sizes {' '.join(map(str, sizes))}: the fit needs at least two "
                           "different lattices (e.g. --sizes 10000 100000)")
    for name, v in (("--steps", steps), ("--repeats", repeats)):
        if v < 1:
            raise ScalingError(f"{name} {v}: must be >= 1")
    for n in sizes:
        if n < 1:
            raise ScalingError(f"--sizes {n}: a particle number must be >= 1")
        for k in kernels:
            try:
                step_scene(3, lattice_side(n) ** 3, k, cutoff, neighbours)
            except SceneError as exc:
                raise ScalingError(f"--sizes {n} ({lattice_side(n)}^3 particles): {exc}; "
                                   "use larger sizes or fewer --neighbours") from None


def _in_fresh_process(call: str) -> dict:
    """Run ``call`` (an expression of psph.bench_scaling returning a dict) in a new
    interpreter with this psph first on the path; its dict, as JSON."""
    import subprocess

    code = ("import json; import psph.bench_scaling as b; "
            f"print(json.dumps(b.{call}))")
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(
        os.pathsep) if p])
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError("the measuring process failed: "
                           + (done.stderr.strip().splitlines() or ["no message"])[-1])
    return json.loads(done.stdout.strip().splitlines()[-1])


def measure_point(kernel: str, n: int, steps: int = STEPS, neighbours=None,
                  cutoff: float = CUTOFF, isolate: bool = True) -> dict:
    """One run at ``lattice_side(n)^3`` particles: :func:`psph.bench_step.measure_step`'s
    figures, slimmed to this benchmark's columns (``per_step_cpu_s`` besides).

    ``isolate`` (default) runs it in a fresh process: in a process that has run
    other points the heap's freed blocks are reused and the peak RSS above the
    baseline reads low.
    """
    if isolate:
        return _in_fresh_process(f"measure_point({kernel!r}, {int(n)!r}, {int(steps)!r}, "
                                 f"{neighbours!r}, {float(cutoff)!r}, False)")
    from psph.bench_step import measure_step, step_scene

    k = lattice_side(n)
    record, _ = measure_step(step_scene(3, k**3, kernel, cutoff, neighbours), steps)
    cpu = [s["cpu_s"] for s in record["per_step"]]
    return {
        "kernel": kernel, "cutoff_l": record["cutoff_l"], "n_target": int(n),
        "n_particles": record["n_particles"], "n_per_axis": record["n_per_axis"],
        "h_over_dx": record["h_over_dx"], "mean_neighbours": record["mean_neighbours"],
        "steps": steps, "cpu_s_per_step": record["median_step_cpu_s"],
        "cpu_s_per_step_min": min(cpu), "cpu_s_per_step_max": max(cpu),
        "wall_s_per_step": record["median_step_wall_s"],
        "updates_per_cpu_s": record["particle_updates_per_s"],
        "updates_per_wall_s": record["particle_updates_per_wall_s"],
        "outside_loops_share": record["outside_loops_share"], "setup_s": record["setup_s"],
        "peak_rss_mib": record["peak_rss_bytes"] / 2**20,
        "baseline_rss_mib": record["baseline_rss_bytes"] / 2**20,
        "bytes_per_particle": record["peak_bytes_per_particle"],
        "peak_rss_source": record["peak_rss_source"], "per_step_cpu_s": cpu,
    }


def _load1() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan


def summarise(rows):
    """Per kernel: the per-N medians over the repeats and the fitted exponents.

    Returns
    -------
    dict
        kernel -> {"n": [...], "cpu_s": [...], "wall_s": [...], "bytes": [...] (the
        largest over the repeats), "updates": [...], "a_cpu": a, "c_cpu": c, "a_wall": a,
        "local_a": [slope between consecutive N]}
    """
    out = {}
    for kernel in dict.fromkeys(r["kernel"] for r in rows):
        mine = [r for r in rows if r["kernel"] == kernel]
        ns = sorted(set(int(r["n_particles"]) for r in mine))
        at = {n: [r for r in mine if int(r["n_particles"]) == n] for n in ns}
        cpu = [statistics.median(r["cpu_s_per_step"] for r in at[n]) for n in ns]
        wall = [statistics.median(r["wall_s_per_step"] for r in at[n]) for n in ns]
        s = {"n": ns, "cpu_s": cpu, "wall_s": wall,
             "bytes": [max(r["bytes_per_particle"] for r in at[n]) for n in ns],
             "updates": [n / c for n, c in zip(ns, cpu)],
             "neighbours": [statistics.median(r["mean_neighbours"] for r in at[n]) for n in ns],
             "runs": [len(at[n]) for n in ns],
             "spread": [max(r["cpu_s_per_step"] for r in at[n])
                        / min(r["cpu_s_per_step"] for r in at[n]) - 1.0 for n in ns],
             "local_a": [math.log(cpu[i + 1] / cpu[i]) / math.log(ns[i + 1] / ns[i])
                         for i in range(len(ns) - 1)]}
        if len(ns) >= 2:
            s["a_cpu"], s["c_cpu"] = fit_power_law(ns, cpu)
            s["a_wall"], _ = fit_power_law(ns, wall)
        out[kernel] = s
    return out


def _fmt(v):
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return "" if v is None else str(v)


def write_rows(path, rows, head=()):
    """The CSV: ``# `` comment lines ``head``, then :data:`COLUMNS`, one row per run."""
    with open(path, "w", newline="") as f:
        f.write("".join(f"# {line}\n" for line in head))
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in COLUMNS])


def read_rows(path):
    """The rows of a CSV written by :func:`write_rows`, numbers as floats (empty: NaN)."""
    with open(path, newline="") as f:
        reader = csv.DictReader(line for line in f if not line.startswith("#"))
        if reader.fieldnames != COLUMNS:
            raise ValueError(f"{path}: columns {reader.fieldnames} are not those of "
                             "psph bench scaling; rerun it")
        rows = []
        for r in reader:
            rows.append({k: (v if k in _TEXT else (float(v) if v != "" else math.nan))
                         for k, v in r.items()})
    return rows


def markdown_table(rows) -> str:
    """Per kernel and N: particles, neighbours, CPU and wall s per step, updates per CPU
    second, bytes per particle; then the fitted exponents."""
    summ = summarise(rows)
    lines = ["| kernel | N | neighbours | CPU s / step | wall s / step | updates / CPU s "
             "| bytes / particle | runs (CPU spread) |", "|---|---|---|---|---|---|---|---|"]
    for kernel, s in summ.items():
        for i, n in enumerate(s["n"]):
            lines.append(f"| {kernel} | {n} | {s['neighbours'][i]:.1f} | {s['cpu_s'][i]:.3g} | "
                         f"{s['wall_s'][i]:.3g} | {s['updates'][i]:.3g} | {s['bytes'][i]:.0f} | "
                         f"{s['runs'][i]} ({100 * s['spread'][i]:.0f} %) |")
    lines.append("")
    for kernel, s in summ.items():
        if "a_cpu" in s:
            lines.append(f"{kernel}: a = {s['a_cpu']:.3f} (CPU time), {s['a_wall']:.3f} (wall); "
                         "between consecutive N: "
                         + ", ".join(f"{a:.2f}" for a in s["local_a"]))
    return "\n".join(lines) + "\n"


def acceptance_lines(rows) -> list:
    """The two scaling targets, per kernel, as measured."""
    out = []
    for kernel, s in summarise(rows).items():
        if "a_cpu" in s:
            out.append(f"{kernel}: a = {s['a_cpu']:.3f} <= {A_MAX}: "
                       f"{'yes' if s['a_cpu'] <= A_MAX else 'NO'}; {s['bytes'][-1]:.0f} B per "
                       f"particle at N = {s['n'][-1]} <= {BYTES_MAX}: "
                       f"{'yes' if s['bytes'][-1] <= BYTES_MAX else 'NO'}")
    return out


def plot(rows, path) -> str:
    """Log-log CPU seconds per step against N (fitted line, N^1 through the first point)
    and bytes per particle against N."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summ = summarise(rows)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for kernel, s in summ.items():
        n = np.array(s["n"], dtype=float)
        line, = ax[0].loglog(n, s["cpu_s"], "o", label=f"{kernel} (CPU)")
        ax[0].loglog(n, s["wall_s"], "x", color=line.get_color(), alpha=0.6,
                     label=f"{kernel} (wall)")
        if "a_cpu" in s:
            ax[0].loglog(n, s["c_cpu"] * n ** s["a_cpu"], "-", color=line.get_color(), lw=1,
                         label=f"fit: N^{s['a_cpu']:.3f}")
            ax[0].loglog(n, s["cpu_s"][0] * n / n[0], ":", color=line.get_color(), lw=1)
        ax[1].semilogx(n, s["bytes"], "o-", color=line.get_color(), label=kernel)
    ax[0].set(xlabel="particles N (3D periodic lattice)", ylabel="seconds per step (median)",
              title="time per step (dotted: N^1 through the first point)")
    ax[1].axhline(BYTES_MAX, color="grey", ls="--", lw=0.8)
    ax[1].set(xlabel="particles N", ylabel="bytes per particle (peak RSS - baseline) / N",
              ylim=(0, 1.15 * max(BYTES_MAX, max(max(s["bytes"]) for s in summ.values()))),
              title="peak memory per particle (dashed: 1 KB)")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- where the memory goes ----------------------------------------------------

def memory_inventory(kernel: str, n: int, neighbours=None, cutoff: float = CUTOFF,
                     top: int = 14, isolate: bool = True) -> dict:
    """Where the memory of one point goes, in bytes per particle.

    In a fresh process (``isolate``): the loops compiled on a small lattice,
    then, with tracemalloc on, the simulation built and two steps run.  Reports
    the peak RSS above the baseline of the set-up (building the particles and
    the first force evaluation) and of a step, tracemalloc's peaks of the same,
    the arrays live at the entry of the force loop by allocating source line
    (the ``top`` largest) and the particle store's fields.  Tracemalloc sees
    numpy's arrays and numba's (its runtime allocates through Python's raw
    allocator), the loops' scratch buffers included; its peak can exceed the
    RSS's because pages of a buffer that are never written are never resident
    (the loops' candidate buffers are sized by all particles, owned and ghosts,
    and only their first few hundred entries are used).  Tracemalloc slows the
    run: this is not a timing.
    """
    if isolate:
        return _in_fresh_process(f"memory_inventory({kernel!r}, {int(n)!r}, {neighbours!r}, "
                                 f"{float(cutoff)!r}, {int(top)!r}, False)")
    import linecache
    import tracemalloc

    import psph.simulation as sim_module
    from psph.bench_step import _memory_status, _reset_peak_rss, measure_step, step_scene
    from psph.kernels import get_kernel
    from psph.simulation import Simulation

    k = lattice_side(n)
    scene = step_scene(3, k**3, kernel, cutoff, neighbours)
    support_dx = scene.kernel.h * k * get_kernel(kernel, 3, cutoff).support
    k_small = min(k, max(6, int(2.0 * support_dx) + 2))
    measure_step(step_scene(3, k_small**3, kernel, cutoff, neighbours), 1)   # compile / load
    base = _memory_status().get("VmRSS", 0)
    if not _reset_peak_rss():
        raise RuntimeError("memory_inventory needs /proc/self/clear_refs (Linux)")
    tracemalloc.start(16)
    sim = Simulation(scene)
    npart = sim.store.n
    build = {"rss": _memory_status()["VmHWM"] - base, "traced": tracemalloc.get_traced_memory()[1]}
    snap = {}
    force = sim_module.hydro_forces_kept

    def at_force_entry(*args):
        snap["live"] = tracemalloc.take_snapshot()
        snap["npart"] = args[1].shape[0]
        return force(*args)

    sim_module.hydro_forces_kept = at_force_entry
    try:
        sim.step()
    finally:
        sim_module.hydro_forces_kept = force
    _reset_peak_rss()
    tracemalloc.reset_peak()
    sim.step()
    step = {"rss": _memory_status()["VmHWM"] - base, "traced": tracemalloc.get_traced_memory()[1]}
    tracemalloc.stop()
    # each block under the innermost psph line that asked for it (numpy's own frames, as
    # in argsort, skipped)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
    package = os.path.join(root, "psph") + os.sep
    by_line = {}
    for st in snap["live"].statistics("traceback"):
        fr = next((f for f in reversed(st.traceback) if f.filename.startswith(package)),
                  st.traceback[-1])
        key = (fr.filename, fr.lineno)
        size, count = by_line.get(key, (0, 0))
        by_line[key] = (size + st.size, count + st.count)
    total = sum(size for size, _ in by_line.values())
    live = [{"bytes_per_particle": size / npart, "blocks": count,
             "where": f"{name.replace(root, '')}:{line}",
             "source": linecache.getline(name, line).strip()}
            for (name, line), (size, count) in sorted(by_line.items(), key=lambda kv: -kv[1][0])]
    return {
        "kernel": kernel, "n_particles": npart, "ghosts_per_particle": snap["npart"] / npart - 1,
        "baseline_rss_mib": base / 2**20,
        "setup_peak_rss_bpp": build["rss"] / npart, "setup_peak_traced_bpp": build["traced"] / npart,
        "step_peak_rss_bpp": step["rss"] / npart, "step_peak_traced_bpp": step["traced"] / npart,
        "live_at_force_loop_bpp": total / npart, "live": live[:top],
        "store_fields": {name: a.nbytes / npart for name, a in sim.store._data.items()},
    }


def format_inventory(inv: dict) -> str:
    """The inventory as text (bytes per particle)."""
    lines = [f"memory inventory: {inv['kernel']}, N = {inv['n_particles']} "
             f"({inv['ghosts_per_particle']:.3f} ghosts per particle), baseline RSS "
             f"{inv['baseline_rss_mib']:.1f} MiB; bytes per particle:",
             f"  set-up (particles built + first force evaluation): peak RSS above baseline "
             f"{inv['setup_peak_rss_bpp']:.0f}, tracemalloc peak {inv['setup_peak_traced_bpp']:.0f}",
             f"  one step: peak RSS above baseline {inv['step_peak_rss_bpp']:.0f}, tracemalloc "
             f"peak {inv['step_peak_traced_bpp']:.0f}",
             f"  live at the force loop's entry (tracemalloc): "
             f"{inv['live_at_force_loop_bpp']:.0f}, largest by allocating line:"]
    for s in inv["live"]:
        lines.append(f"    {s['bytes_per_particle']:7.1f}  {s['where']:40s} {s['source'][:80]}")
    fields = inv["store_fields"]
    lines.append(f"  particle store: {sum(fields.values()):.0f} in {len(fields)} fields ("
                 + ", ".join(f"{k} {v:g}" for k, v in fields.items()) + ")")
    return "\n".join(lines) + "\n"


def profile_step(kernel: str, n: int, steps: int = 2, neighbours=None, cutoff: float = CUTOFF,
                 share: float = 0.01):
    """Where a step's time goes: cProfile on the thread's CPU clock over ``steps`` steps
    (after a warm-up step) of the scene at ``lattice_side(n)^3`` particles.

    Returns (CPU seconds per step, [(cumulative share, own share, "file:function")] of the
    functions above ``share`` of the time, largest first).
    """
    import cProfile
    import pstats

    from psph.bench_step import step_scene
    from psph.simulation import Simulation

    Simulation(step_scene(3, 7**3, kernel, cutoff, neighbours)).step()    # compile / load
    sim = Simulation(step_scene(3, lattice_side(n) ** 3, kernel, cutoff, neighbours))
    sim.step()
    prof = cProfile.Profile(time.thread_time)
    t0 = time.thread_time()
    prof.enable()
    for _ in range(steps):
        sim.step()
    prof.disable()
    total = time.thread_time() - t0
    rows = [(ct / total, tt / total, f"{os.path.basename(f)}:{name}")
            for (f, _, name), (_, _, tt, ct, _) in pstats.Stats(prof).stats.items()]
    return total / steps, sorted((r for r in rows if r[0] >= share), reverse=True)


# -- the whole benchmark --------------------------------------------------------

def run_scaling(kernels=None, sizes=None, steps=STEPS, repeats=REPEATS, neighbours=None,
                cutoff=CUTOFF, quick=False, out_dir="benchmarks/results", img_dir=None,
                inventory=True, command=None, echo=print, measure=measure_point,
                inventory_fn=memory_inventory):
    """Measure every (repeat, N, kernel) one at a time, each in a fresh process, the
    repeats interleaved; write ``step_scaling[_quick].csv`` (rows as they come), the
    sidecar ``.txt`` and the plot ``step_scaling[_quick].png`` into ``img_dir``
    (default ``out_dir``).  ``inventory``: also :func:`memory_inventory` at the
    largest N of the first kernel.

    Returns
    -------
    (str, list of dict)
        The CSV path and its rows.
    """
    from psph.bench import machine_info

    kernels = list(kernels or KERNELS)
    sizes = sorted(set(int(n) for n in (sizes or (QUICK_SIZES if quick else SIZES))))
    check_arguments(kernels, sizes, steps, repeats, neighbours, cutoff)
    stem = "step_scaling_quick" if quick else "step_scaling"
    os.makedirs(out_dir, exist_ok=True)
    csv_path = os.path.join(out_dir, stem + ".csv")
    txt_path = os.path.join(out_dir, stem + ".txt")
    machine = machine_info()
    head = [f"psph bench scaling: kernels {' '.join(kernels)}, N {' '.join(map(str, sizes))} "
            f"(nearest cubes), {steps} steps per run, {repeats} run(s) per point",
            f"command: {command or ' '.join(['psph'] + sys.argv[1:])}",
            f"date: {machine['date']}",
            f"machine: {machine['cpu_model']}, {machine['cores']} cores, {machine['platform']}",
            f"python {machine['python']}, numpy {machine['numpy']}, numba {machine['numba']}",
            f"load average at start: {machine['load_average']}",
            "time: median over the steps of the thread's CPU time of one step (wall beside); "
            "memory: (peak RSS from building the simulation to the last step - RSS before it) "
            "/ N, each run in a fresh process"]
    rows = []
    t0 = time.perf_counter()
    for rep in range(repeats):
        for n in sizes:
            for kernel in kernels:
                before = _load1()
                row = measure(kernel, n, steps, neighbours, cutoff)
                row.update(repeat=rep, load_before=before, load_after=_load1())
                rows.append(row)
                write_rows(csv_path, rows, head)
                echo(f"[{len(rows)}/{repeats * len(sizes) * len(kernels)}] {kernel:8s} "
                     f"N = {row['n_particles']:8d}  {row['cpu_s_per_step']:.3g} CPU s/step "
                     f"({row['wall_s_per_step']:.3g} wall)  {row['updates_per_cpu_s']:.3g} "
                     f"updates/s  {row['bytes_per_particle']:.0f} B/particle  load "
                     f"{before:.1f}-{row['load_after']:.1f}")
    text = head + [f"load average at end: {list(os.getloadavg()) if hasattr(os, 'getloadavg') else None}",
                   f"wall time: {time.perf_counter() - t0:.0f} s", "", markdown_table(rows)]
    text += acceptance_lines(rows)
    if inventory:
        inv = inventory_fn(kernels[0], sizes[-1], neighbours, cutoff)
        text += ["", format_inventory(inv)]
        with open(os.path.join(out_dir, stem + "_inventory.json"), "w") as f:
            json.dump(inv, f, indent=1)
    with open(txt_path, "w") as f:
        f.write("\n".join(text).rstrip("\n") + "\n")
    echo("\n".join(text[len(head) + 3:]))
    png = plot(rows, os.path.join(img_dir or out_dir, stem + ".png"))
    echo(f"wrote {csv_path}, {txt_path}, {png}")
    return csv_path, rows
