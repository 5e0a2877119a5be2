"""Pair-interaction throughput of the density and force loops (``psph bench``).

A "pair interaction" is a pair (i, j), j != i, with r_ij inside the kernel
support that a loop evaluates; a "candidate" is any j the loop looks at (every
particle of every neighbour cell, i itself included).  Both are counted by
:func:`pair_counts`, which walks the cells exactly as the loops do, and the
throughput is pairs / (median time of one call), the time being the CPU
time of the calling thread (``time.thread_time``): on an idle machine it is
the wall time, on a shared one it leaves out the time the thread waited for
a core (the wall-clock figure is recorded too, ``pairs_per_wall_s``).

Each case is a jittered unit lattice (uniform offsets of up to ``JITTER``
spacings per axis, seeded) with fixed h chosen so that the support of radius
``support * h`` holds ``NEIGHBOURS[dim]`` lattice cells' worth of volume.  The
targets are the particles at least one support radius inside the box, so
every target sees a complete neighbour set, as a rank does with its ghosts.
The loops are serial ``@njit`` functions: the figures are single-thread.
"""
from __future__ import annotations

import datetime
import json
import math
import os
import platform
import statistics
import time

import numpy as np
from numba import njit

from psph.kernels import KERNELS, get_kernel
from psph.neighbours import build_cell_grid
from psph.physics.density import density_sum
from psph.physics.hydro import MONAGHAN, hydro_forces

#: Mean number of neighbours inside the support, per dimension.
NEIGHBOURS = {1: 10, 2: 40, 3: 100}
#: Truncation radius l (units of h) of the Gaussian and GASPHER kernels (the
#: compact kernels keep their own support).
CUTOFF = 3.0
#: Uniform random offset of the lattice points, in spacings.
JITTER = 0.2
#: Particles per axis: (full, quick).  3D full: 54^3 = 157464 particles,
#: 48^3 = 110592 targets.
N_PER_AXIS = {1: (200000, 20000), 2: (400, 110), 3: (54, 30)}
CELLS_PER_CUTOFF = (1, 2, 3)
#: Monaghan viscosity parameters of the force loop (the scene defaults).
ALPHA, BETA, XI = 1.0, 2.0, 0.1
GAMMA = 5.0 / 3.0

_UNIT_BALL = {1: 2.0, 2: math.pi, 3: 4.0 * math.pi / 3.0}


@njit(cache=True)
def pair_counts(targets, pos, h, cell_coord, cell_start, dims, offsets, support):
    """(candidates, pairs) that the density and force loops visit for ``targets``.

    Same cell walk as :func:`psph.physics.density.density_sum`; a pair is
    0 < r_ij^2 < (support h_i)^2.
    """
    cand = 0
    pairs = 0
    for t in range(targets.size):
        i = targets[t]
        cut2 = (support * h[i]) * (support * h[i])
        for o in range(offsets.shape[0]):
            cx = cell_coord[i, 0] + offsets[o, 0]
            cy = cell_coord[i, 1] + offsets[o, 1]
            cz = cell_coord[i, 2] + offsets[o, 2]
            if cx < 0 or cy < 0 or cz < 0 or cx >= dims[0] or cy >= dims[1] or cz >= dims[2]:
                continue
            c = (cz * dims[1] + cy) * dims[0] + cx
            for j in range(cell_start[c], cell_start[c + 1]):
                cand += 1
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                dz = pos[i, 2] - pos[j, 2]
                r2 = dx * dx + dy * dy + dz * dz
                if r2 < cut2 and r2 > 0.0:
                    pairs += 1
    return cand, pairs


def machine_info() -> dict:
    """CPU model, core count and library versions of the machine running this."""
    import numba

    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu_model": model,
        "cores": os.cpu_count(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def lattice_case(dim: int, n_per_axis: int, kernel_name: str, cells_per_cutoff: int,
                 neighbours: float | None = None, seed: int = 1) -> dict:
    """Sorted arrays and loop arguments for one benchmark case.

    Returns a dict with the sorted particle arrays, the cell grid, the target
    rows, the kernel and the counts of :func:`pair_counts`.
    """
    nb = NEIGHBOURS[dim] if neighbours is None else neighbours
    kern = get_kernel(kernel_name, dim, cutoff=CUTOFF)
    radius = (nb / _UNIT_BALL[dim]) ** (1.0 / dim)     # lattice spacing 1
    h = radius / kern.support
    rng = np.random.default_rng(seed)
    axes = [np.arange(n_per_axis, dtype=np.float64) + 0.5] * dim
    grid_pts = np.meshgrid(*axes, indexing="ij")
    n = n_per_axis**dim
    pos = np.zeros((n, 3))
    for a in range(dim):
        pos[:, a] = grid_pts[a].ravel()
    pos[:, :dim] += rng.uniform(-JITTER, JITTER, (n, dim))
    vel = np.zeros((n, 3))
    vel[:, :dim] = rng.uniform(-0.1, 0.1, (n, dim))
    ids = np.arange(n, dtype=np.int64)
    grid = build_cell_grid(pos, ids, radius, dim, cells_per_cutoff)
    pos = np.ascontiguousarray(pos[grid.order])
    vel = np.ascontiguousarray(vel[grid.order])
    inside = np.all((pos[:, :dim] > radius) & (pos[:, :dim] < n_per_axis - radius), axis=1)
    targets = np.flatnonzero(inside).astype(np.int64)
    mass = np.ones(n)
    hh = np.full(n, h)
    cand, pairs = pair_counts(targets, pos, hh, grid.cell_coord, grid.cell_start, grid.dims,
                              grid.offsets, kern.support)
    return {"dim": dim, "kernel": kern, "cells_per_cutoff": cells_per_cutoff, "h": h,
            "radius": radius, "neighbours_target": nb, "pos": pos, "vel": vel, "mass": mass,
            "hh": hh, "grid": grid, "targets": targets, "all_rows": np.arange(n, dtype=np.int64),
            "candidates": int(cand), "pairs": int(pairs)}


def _density_call(case, fn):
    k, g = case["kernel"], case["grid"]
    return lambda targets: fn(targets, case["pos"], case["mass"], case["hh"], g.cell_coord,
                              g.cell_start, g.dims, g.offsets, k.code, k.dim, k.norm,
                              k.support, k.self_term)


def _hydro_inputs(case, density_fn):
    """Density, pressure (ideal gas, u = 1) and sound speed of every particle."""
    rho, _ = _density_call(case, density_fn)(case["all_rows"])
    rho = np.where(rho > 0.0, rho, 1.0)
    pres = (GAMMA - 1.0) * rho * 1.0
    cs = np.sqrt(GAMMA * pres / rho)
    return rho, pres, cs


def _hydro_call(case, fn, rho, pres, cs):
    k, g = case["kernel"], case["grid"]
    return lambda targets: fn(targets, case["pos"], case["vel"], case["mass"], case["hh"], rho,
                              pres, cs, g.cell_coord, g.cell_start, g.dims, g.offsets, k.code,
                              k.dim, k.norm, k.support, MONAGHAN, ALPHA, BETA, XI)


def _time(call, targets, repeats):
    """(CPU seconds of this thread, wall seconds) of each of ``repeats`` calls."""
    call(targets)                                       # warm-up (compiles or loads the cache)
    cpu, wall = [], []
    for _ in range(repeats):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        call(targets)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return cpu, wall


def measure_case(case: dict, repeats: int, density_fn=density_sum, hydro_fn=hydro_forces,
                 label: str = "") -> list[dict]:
    """Time the density and force loops on one case; one record per loop.

    ``density_fn`` / ``hydro_fn`` default to the package's loops; another
    implementation with the same signature (e.g. an older version of the
    loops) can be passed for a side-by-side comparison.
    """
    rho, pres, cs = _hydro_inputs(case, density_fn)
    out = []
    for loop, call in (("density", _density_call(case, density_fn)),
                       ("force", _hydro_call(case, hydro_fn, rho, pres, cs))):
        times, wall = _time(call, case["targets"], repeats)
        med = statistics.median(times)
        k = case["kernel"]
        nt = int(case["targets"].size)
        out.append({
            "label": label, "dim": case["dim"], "kernel": k.name, "loop": loop,
            "cells_per_cutoff": case["cells_per_cutoff"],
            "n_particles": int(case["pos"].shape[0]), "n_targets": nt,
            "h": case["h"], "support": k.support, "cutoff_radius": case["radius"],
            "neighbours_target": case["neighbours_target"],
            "mean_neighbours": case["pairs"] / nt,
            "candidates": case["candidates"], "pairs": case["pairs"],
            "pair_fraction": case["pairs"] / case["candidates"],
            "repeats": repeats, "cpu_times_s": times, "wall_times_s": wall, "median_s": med,
            "median_wall_s": statistics.median(wall),
            "pairs_per_s": case["pairs"] / med, "candidates_per_s": case["candidates"] / med,
            "pairs_per_wall_s": case["pairs"] / statistics.median(wall),
        })
    return out


def run_cases(quick: bool = False, repeats: int | None = None, density_fn=density_sum,
              hydro_fn=hydro_forces, label: str = "", kernels=None, dims=(1, 2, 3),
              cells_per_cutoff=CELLS_PER_CUTOFF, verbose: bool = True) -> list[dict]:
    """Measure every (dim, kernel, cells_per_cutoff) case; a list of records."""
    reps = repeats if repeats is not None else (3 if quick else 7)
    records = []
    for dim in dims:
        npa = N_PER_AXIS[dim][1 if quick else 0]
        for name in (kernels or tuple(KERNELS)):
            for cpc in cells_per_cutoff:
                case = lattice_case(dim, npa, name, cpc)
                recs = measure_case(case, reps, density_fn, hydro_fn, label)
                records.extend(recs)
                if verbose:
                    for r in recs:
                        print(_row(r), flush=True)
    return records


_HEAD = (f"{'dim':>3} {'kernel':<11} {'loop':<7} {'cpc':>3} {'targets':>8} {'nngb':>6} "
         f"{'pairs':>10} {'cand':>11} {'ratio':>5} {'median s':>9} {'pairs/s':>9} {'cand/s':>9} "
         f"{'wall p/s':>9}")


def _row(r: dict) -> str:
    return (f"{r['dim']:>3} {r['kernel']:<11} {r['loop']:<7} {r['cells_per_cutoff']:>3} "
            f"{r['n_targets']:>8} {r['mean_neighbours']:>6.1f} {r['pairs']:>10} "
            f"{r['candidates']:>11} {r['pair_fraction']:>5.3f} {r['median_s']:>9.4f} "
            f"{r['pairs_per_s']:>9.3g} {r['candidates_per_s']:>9.3g} {r['pairs_per_wall_s']:>9.3g}")


def _load(d: dict) -> str:
    la = d.get("load_average")
    return "n/a" if not la else "/".join(f"{x:.2f}" for x in la)


def format_table(records: list[dict], machine: dict, settings: dict) -> str:
    """The readable text version of a benchmark run."""
    lines = [
        "psph loop benchmark: pair interactions per second (single thread, median of "
        f"{settings['repeats']} calls after a warm-up call)",
        f"machine : {machine['cpu_model']}, {machine['cores']} cores, "
        f"{machine['platform']}",
        f"software: python {machine['python']}, numba {machine['numba']}, "
        f"numpy {machine['numpy']}",
        f"date    : {machine['date']} (load average at start {_load(machine)}, at end "
        f"{_load(settings)})",
        f"command : {settings['command']}",
        f"cases   : jittered unit lattice (jitter {JITTER}), fixed h for "
        f"{', '.join(f'{d}D {n}' for d, n in NEIGHBOURS.items())} neighbours inside "
        f"the support; Gaussian and GASPHER l = {CUTOFF:g}, cubic and Wendland support 2h, "
        "quintic 3h; force loop "
        f"with Monaghan AV (alpha {ALPHA:g}, beta {BETA:g}).",
        "          pairs = (i, j != i) inside the support, cand = j examined, "
        "ratio = pairs / cand, nngb = pairs per target, cpc = cells_per_cutoff,",
        "          median s = median CPU time of the thread per call, pairs/s and cand/s from "
        "it, wall p/s from the median wall time",
        "",
        _HEAD,
    ]
    lines += [_row(r) for r in records]
    lines += ["", "3D GASPHER summary (pairs/s):"]
    for cpc in CELLS_PER_CUTOFF:
        sel = {r["loop"]: r for r in records
               if r["dim"] == 3 and r["kernel"] == "gasper" and r["cells_per_cutoff"] == cpc}
        if sel:
            lines.append(f"  cells_per_cutoff {cpc}: density {sel['density']['pairs_per_s']:.3g}, "
                         f"force {sel['force']['pairs_per_s']:.3g}")
    return "\n".join(lines) + "\n"


def run_loop_benchmark(quick: bool = False, out_dir: str = "benchmarks/results") -> dict:
    """Measure the loops and write ``loops_{full,quick}.{json,txt}`` to ``out_dir``.

    Parameters
    ----------
    quick : bool, default False
        Small problem sizes and 3 repeats (well under 30 s once compiled).
    out_dir : str, default "benchmarks/results"

    Returns
    -------
    dict
        ``{"machine": ..., "settings": ..., "results": [...]}``, as written to JSON.
    """
    import sys

    t0 = time.perf_counter()
    repeats = 3 if quick else 7
    tag = "quick" if quick else "full"
    settings = {
        "quick": quick, "repeats": repeats, "neighbours": NEIGHBOURS, "cutoff_l": CUTOFF,
        "jitter": JITTER, "n_per_axis": {d: v[1 if quick else 0] for d, v in N_PER_AXIS.items()},
        "cells_per_cutoff": list(CELLS_PER_CUTOFF), "alpha": ALPHA, "beta": BETA, "xi": XI,
        "command": " ".join(["python"] + [os.path.basename(sys.argv[0])] + sys.argv[1:])
        if sys.argv and sys.argv[0] else "run_loop_benchmark",
    }
    machine = machine_info()
    print(_HEAD, flush=True)
    records = run_cases(quick=quick, repeats=repeats)
    settings["wall_s"] = time.perf_counter() - t0
    settings["load_average"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    doc = {"machine": machine, "settings": settings, "results": records}
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, f"loops_{tag}.json"), "w") as f:
        json.dump(doc, f, indent=1)
    text = format_table(records, machine, settings)
    with open(os.path.join(out_dir, f"loops_{tag}.txt"), "w") as f:
        f.write(text)
    print(text.split("\n\n")[-1], end="")
    print(f"wrote {os.path.join(out_dir, f'loops_{tag}.{{json,txt}}')} "
          f"in {settings['wall_s']:.1f} s")
    return doc
