"""Whole-step throughput (``psph bench step``): a jittered periodic lattice, hydro + AV.

:func:`step_scene` builds the scene (a ``lattice`` setup: unit box, unit
density, u = 1, ideal gas, Monaghan AV, fixed h for a given number of
neighbours), :func:`measure_step` times ``steps`` calls of
:meth:`psph.simulation.Simulation.step` after a warm-up step and, inside
them, the density and force loops (:class:`_LoopClock`), and
:func:`run_step_benchmark` prints the figures and writes them to
``benchmarks/results/step_{dim}d_{kernel}_n{n}.json``.

* particle updates per second = N / (median thread CPU time of one step);
* pairs per second of a pass = its pairs (i, j != i inside the support, i
  owned; the density loop's own neighbour counts, also for a force loop that
  reads the density loop's kept rows, else :func:`psph.bench.pair_counts`)
  / the median CPU time of that loop in a step;
* the share of the step outside the two loops = 1 - (density + force loop
  time) / step time, median over the steps;
* memory per particle = (peak RSS from building the simulation to the last
  step - RSS before it) / N, the compiled loops already loaded.

The lattice, jitter, cutoff and AV parameters are those of the loop benchmark
(:mod:`psph.bench`); times are thread CPU time (robust on a shared machine),
with the wall clock beside them.
"""
from __future__ import annotations

import contextlib
import json
import os
import statistics
import time

from psph.bench import (ALPHA, BETA, CUTOFF, GAMMA, JITTER, NEIGHBOURS, XI, _UNIT_BALL, _load,
                        machine_info, pair_counts)
from psph.kernels import get_kernel

#: Steps timed after the warm-up step when ``--steps`` is not given.
STEPS = 10


def step_scene(dim: int, n: int, kernel: str = "gasper", cutoff: float = CUTOFF,
               neighbours: float | None = None, seed: int = 1,
               reproducibility: str = "bitwise"):
    """The scene of ``psph bench step``: a jittered periodic lattice of ``n`` particles.

    Unit box and density, u = 1, ideal gas (gamma 5/3), Monaghan AV (the scene
    defaults), fixed h such that the support holds ``neighbours`` lattice cells'
    worth of volume (default :data:`NEIGHBOURS`), jitter :data:`JITTER` spacings.

    Raises
    ------
    psph.scene.SceneError
        ``n`` is not a perfect ``dim``-th power, or the support would reach
        farther than half the box (a particle would meet its own image).
    """
    from psph.scene import SceneError, resolve

    k = int(round(n ** (1.0 / dim)))
    if k**dim != n:
        near = sorted({max(k - 1, 1) ** dim, k**dim, (k + 1) ** dim})
        raise SceneError(f"--n {n}: the {dim}D lattice needs a perfect "
                         f"{'square' if dim == 2 else 'cube'}, e.g. {', '.join(map(str, near))}")
    nb = NEIGHBOURS[dim] if neighbours is None else float(neighbours)
    spec = get_kernel(kernel, dim, cutoff=cutoff)
    dx = 1.0 / k
    radius = (nb / _UNIT_BALL[dim]) ** (1.0 / dim) * dx
    if radius >= 0.5:
        raise SceneError(f"--n {n} is too small for {nb:g} neighbours: the support "
                         f"({radius / dx:.2f} spacings) must stay under half the box "
                         f"({k / 2:g} spacings)")
    return resolve({
        "scene": {"name": f"bench_step_{dim}d_{kernel}", "dimension": dim, "end_time": 1e30,
                  "description": "psph bench step: jittered periodic lattice"},
        # GASPHER as the paper prints it (j != i): the form the throughput figures and the
        # baseline measured; the Shepard default adds two passes (docs/performance.md)
        "kernel": {"type": kernel, "h": radius / spec.support, "cutoff": float(cutoff)}
        | ({"self_term": "exclude"} if kernel == "gasper" else {}),
        "eos": {"type": "ideal", "gamma": GAMMA},
        "physics": {"artificial_viscosity": "monaghan", "alpha": ALPHA, "beta": BETA,
                    "xi": XI},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "parallel": {"reproducibility": reproducibility},
        "setup": {"kind": "lattice", "n_per_axis": k, "jitter": JITTER, "seed": seed},
    }, "psph bench step")


def _memory_status() -> dict:
    """VmRSS and VmHWM (peak RSS) of this process in bytes, from /proc/self/status."""
    out = {}
    try:
        with open("/proc/self/status") as f:
            for line in f:
                key = line.split(":", 1)[0]
                if key in ("VmRSS", "VmHWM"):
                    out[key] = int(line.split()[1]) * 1024
    except OSError:
        pass
    return out


def _reset_peak_rss() -> bool:
    """Restart the peak-RSS count (Linux: clear_refs 5); False where it cannot."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class _LoopClock:
    """Times the density and force loops inside :meth:`Simulation.step`.

    :meth:`installed` swaps ``psph.simulation``'s density loops
    (``density_sum``, ``density_sum_keep``, the fast mode's and the cap's) and
    force loops for wrappers that time each call (thread CPU and wall) and
    count its pairs, so the real step is measured without instrumenting it.
    A force pass that reads the density pass's kept rows has that pass's
    pairs; one that selects its own has them counted by :func:`pair_counts`
    outside the timed call, and that bookkeeping time is recorded
    (``overhead``) and subtracted from the step.
    """

    def __init__(self):
        self.calls = []          # (pass, cpu s, wall s, pairs, candidates)
        self.overhead_cpu = 0.0
        self.overhead_wall = 0.0

    def _density(self, fn):
        def timed(*args):
            c0, w0 = time.thread_time(), time.perf_counter()
            out = fn(*args)             # (rho, nngb) or (rho, nngb, kept rows...)
            c1, w1 = time.thread_time(), time.perf_counter()
            self.calls.append(("density", c1 - c0, w1 - w0, int(out[1].sum()), None))
            self.overhead_cpu += time.thread_time() - c1
            self.overhead_wall += time.perf_counter() - w1
            return out
        return timed

    def _force(self, fn):
        def timed(*args):
            c0, w0 = time.thread_time(), time.perf_counter()
            out = fn(*args)
            c1, w1 = time.thread_time(), time.perf_counter()
            if len(args) > 20 and len(args[20]):
                # the density pass's kept rows: the same pair set as its own count
                pairs = next(c[3] for c in reversed(self.calls) if c[0] == "density")
                self.calls.append(("force", c1 - c0, w1 - w0, pairs, 0))
                return out
            targets, pos, h = args[0], args[1], args[4]
            cell_coord, cell_start, dims, offsets, support = args[8:12] + (args[15],)
            cand, pairs = pair_counts(targets, pos, h, cell_coord, cell_start, dims, offsets,
                                      support)
            self.calls.append(("force", c1 - c0, w1 - w0, int(pairs), int(cand)))
            self.overhead_cpu += time.thread_time() - c1
            self.overhead_wall += time.perf_counter() - w1
            return out
        return timed

    def _force_once(self, fn):
        """The fast mode's and the cap's force loop: its pairs are the density pass's (the
        same pair set), so they are taken from the last density call, not counted again."""
        def timed(*args):
            c0, w0 = time.thread_time(), time.perf_counter()
            out = fn(*args)
            c1, w1 = time.thread_time(), time.perf_counter()
            pairs = next(c[3] for c in reversed(self.calls) if c[0] == "density")
            self.calls.append(("force", c1 - c0, w1 - w0, pairs, 0))
            return out
        return timed

    def installed(self):
        import psph.simulation as sim_module

        @contextlib.contextmanager
        def swap():
            names = ("density_sum", "density_sum_keep", "hydro_forces_kept",
                     "density_pairs_once", "hydro_pairs_once", "density_capped",
                     "hydro_forces_capped")
            wrap = (self._density, self._density, self._force, self._density,
                    self._force_once, self._density, self._force_once)
            saved = {name: getattr(sim_module, name) for name in names}
            for name, w in zip(names, wrap):
                setattr(sim_module, name, w(saved[name]))
            try:
                yield self
            finally:
                for name, fn in saved.items():
                    setattr(sim_module, name, fn)
        return swap()

    def take(self):
        """The calls and overhead since the last take, then reset."""
        calls, oc, ow = self.calls, self.overhead_cpu, self.overhead_wall
        self.calls, self.overhead_cpu, self.overhead_wall = [], 0.0, 0.0
        return calls, oc, ow


def measure_step(scene, steps: int = STEPS):
    """Time ``steps`` steps of ``scene`` after one warm-up step; (record, simulation).

    A simulation of the same kernel and h / dx on a small lattice runs first, so
    that the loops are compiled (or loaded from the cache) before the memory
    baseline is taken.  Each step is timed with the thread's CPU time and the wall clock;
    the density and force loops inside it by :class:`_LoopClock`.  Memory is
    the peak RSS from building the simulation to the last step, above the RSS
    before it was built (the interpreter and the compiled loops), per particle.
    """
    from psph.scene import resolve
    from psph.simulation import Simulation

    if steps < 1:
        raise ValueError(f"--steps {steps}: must be >= 1")
    clock = _LoopClock()
    k_axis = scene.setup.n_per_axis
    spec = get_kernel(scene.kernel.type, scene.dim, scene.kernel.cutoff)
    support_dx = spec.support * scene.kernel.h * k_axis      # support radius in spacings
    small = scene.to_dict()
    small["setup"]["n_per_axis"] = k_small = min(k_axis, max(6, int(2.0 * support_dx) + 2))
    small["kernel"]["h"] = scene.kernel.h * k_axis / k_small
    warm = Simulation(resolve(small, scene.source))
    warm.step()
    with clock.installed():
        warm.step()                      # the wrappers' own first call (pair_counts)
    del warm
    base = _memory_status()
    reset = _reset_peak_rss()
    t0 = time.perf_counter()
    with clock.installed():
        sim = Simulation(scene)
        setup_s = time.perf_counter() - t0
        sim.step()                       # warm-up
        clock.take()
        per_step = []
        for _ in range(steps):
            c0, w0 = time.thread_time(), time.perf_counter()
            sim.step()
            cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
            calls, oc, ow = clock.take()
            dens = [c for c in calls if c[0] == "density"]
            force = [c for c in calls if c[0] == "force"]
            per_step.append({
                "cpu_s": cpu - oc, "wall_s": wall - ow,
                "density_cpu_s": sum(c[1] for c in dens),
                "density_wall_s": sum(c[2] for c in dens),
                "force_cpu_s": sum(c[1] for c in force),
                "force_wall_s": sum(c[2] for c in force),
                "density_pairs": sum(c[3] for c in dens),
                "force_pairs": sum(c[3] for c in force),
                "force_candidates": sum(c[4] for c in force),
                "density_calls": len(dens), "force_calls": len(force),
            })
    mem = _memory_status()
    n = sim.store.n
    peak = mem.get("VmHWM") if reset else None
    if peak is None:
        import resource
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    baseline = base.get("VmRSS", 0)
    med = {key: statistics.median(s[key] for s in per_step)
           for key in ("cpu_s", "wall_s", "density_cpu_s", "density_wall_s", "force_cpu_s",
                       "force_wall_s")}
    loops_cpu = [s["density_cpu_s"] + s["force_cpu_s"] for s in per_step]
    k = sim.physics.kernel
    dpairs = statistics.median(s["density_pairs"] for s in per_step)
    fpairs = statistics.median(s["force_pairs"] for s in per_step)
    record = {
        "dim": scene.dim, "kernel": k.name, "support": k.support,
        "cutoff_l": scene.kernel.cutoff if k.name in ("gaussian", "gasper") else None,
        "n_particles": n, "n_per_axis": scene.setup.n_per_axis, "jitter": JITTER,
        "h": scene.kernel.h, "h_over_dx": scene.kernel.h * scene.setup.n_per_axis,
        "neighbours_target": _UNIT_BALL[scene.dim] * support_dx**scene.dim,
        "mean_neighbours": dpairs / n,
        "cells_per_cutoff": scene.kernel.cells_per_cutoff,
        "artificial_viscosity": scene.physics.artificial_viscosity,
        "alpha": scene.physics.alpha, "beta": scene.physics.beta,
        "reproducibility": scene.parallel.reproducibility,
        "steps": steps, "setup_s": setup_s, "per_step": per_step,
        "median_step_cpu_s": med["cpu_s"], "median_step_wall_s": med["wall_s"],
        "particle_updates_per_s": n / med["cpu_s"],
        "particle_updates_per_wall_s": n / med["wall_s"],
        "density_pairs_per_s": dpairs / med["density_cpu_s"],
        "force_pairs_per_s": fpairs / med["force_cpu_s"],
        "density_pairs_per_wall_s": dpairs / med["density_wall_s"],
        "force_pairs_per_wall_s": fpairs / med["force_wall_s"],
        "outside_loops_share": statistics.median(
            1.0 - lc / s["cpu_s"] for lc, s in zip(loops_cpu, per_step)),
        "peak_rss_bytes": peak, "baseline_rss_bytes": baseline,
        "peak_rss_source": "VmHWM since the simulation was built" if reset
        else "ru_maxrss over the whole process (peak could not be reset)",
        "peak_bytes_per_particle": (peak - baseline) / n,
    }
    return record, sim


def format_step(record: dict, machine: dict) -> str:
    """The printed summary of ``psph bench step``."""
    r = record
    trunc = f", l = {r['cutoff_l']:g}" if r["cutoff_l"] is not None else ""
    return "\n".join([
        f"psph bench step: {r['dim']}D {r['kernel']} (support {r['support']:g} h{trunc}), "
        f"{r['n_particles']} particles ({r['n_per_axis']}^{r['dim']} periodic lattice, "
        f"jitter {r['jitter']:g} dx), h = {r['h_over_dx']:.3f} dx, "
        f"{r['mean_neighbours']:.1f} neighbours, Monaghan AV, "
        f"{r.get('reproducibility', 'bitwise')} mode",
        f"  {r['steps']} steps after a warm-up step; medians over the steps of the thread's "
        "CPU time (wall clock in brackets)",
        f"  particle updates per second   {r['particle_updates_per_s']:.3g}"
        f"  ({r['particle_updates_per_wall_s']:.3g})",
        f"  density pass pairs per second {r['density_pairs_per_s']:.3g}"
        f"  ({r['density_pairs_per_wall_s']:.3g})",
        f"  force pass pairs per second   {r['force_pairs_per_s']:.3g}"
        f"  ({r['force_pairs_per_wall_s']:.3g})",
        f"  outside the two loops         {100 * r['outside_loops_share']:.1f} % of the step",
        f"  peak memory                   {r['peak_bytes_per_particle']:.0f} B per particle "
        f"(peak RSS {r['peak_rss_bytes'] / 2**20:.1f} MiB, "
        f"{r['baseline_rss_bytes'] / 2**20:.1f} MiB before the particles)",
        f"  machine: {machine['cpu_model']}, {machine['cores']} cores, load average "
        f"{_load(machine)} at start",
    ]) + "\n"


def run_step_benchmark(dim: int, n: int, kernel: str = "gasper", cutoff: float = CUTOFF,
                       steps: int = STEPS, neighbours: float | None = None,
                       out_dir: str = "benchmarks/results",
                       reproducibility: str = "bitwise") -> dict:
    """``psph bench step``: measure, print and write ``step_{dim}d_{kernel}_n{n}.json``.

    Returns
    -------
    dict
        ``{"machine": ..., "settings": ..., "result": ...}``, as written to JSON.
    """
    import sys

    scene = step_scene(dim, n, kernel, cutoff, neighbours, reproducibility=reproducibility)
    machine = machine_info()
    record, _ = measure_step(scene, steps)
    settings = {
        "command": " ".join(["psph"] + sys.argv[1:]) if sys.argv and sys.argv[0]
        else "run_step_benchmark",
        "dim": dim, "n": n, "kernel": kernel, "cutoff": cutoff, "steps": steps,
        "reproducibility": reproducibility,
        "neighbours": record["neighbours_target"],
        "load_average_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    doc = {"machine": machine, "settings": settings, "result": record}
    os.makedirs(out_dir, exist_ok=True)
    fast = "_fast" if reproducibility == "fast" else ""
    path = os.path.join(out_dir, f"step_{dim}d_{kernel}_n{n}{fast}.json")
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
    print(format_step(record, machine), end="")
    print(f"  wrote {path}")
    return doc
