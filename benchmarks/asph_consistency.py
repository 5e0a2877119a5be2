"""Why the symmetrised (A19) ASPH moves Sod A's shock: the missing Omega, measured.

    python benchmarks/asph_consistency.py [--scene jobs/sod_a.toml] [--etas 1.0 1.1 1.2 1.5]
                                          [--forms symmetrised symmetrised_omega grad_h]

1. On an infinite lattice (1D, 2D, 3D, cubic spline) with h solved from
   rho h^d = m eta^d: the summation density's bias rho / rho_true and
   Omega = 1 + h / (d rho) drho/dh (eq. A23) for each eta.

2. The A19 form takes its forces and du/dt from grad W at fixed h, while the
   density it reads also follows h: in a uniform compression the density
   changes 1/Omega as much as the fixed-h sum says, du/dt Omega times as much
   as p/rho^2 drho/dt, and the pressure force is Omega p.  The scheme is then
   a gas with p_eff = Omega (gamma - 1) rho u, i.e. gamma_eff = 1 + Omega (gamma - 1);
   the exact Riemann solution of that gas predicts where its shock is.

3. Sod A (the scene as shipped, 2001 particles) with asph at each eta and each
   adaptive form: L1 errors (psph compare's norm), the shock position against
   the exact one and the gamma_eff prediction, the entropy p / rho^gamma of the
   left star plateau over its initial value, the total-energy drift, and
   L1(rho) with the lattice bias of step 1 divided out.

Writes benchmarks/results/asph_consistency.txt and .json.

    python benchmarks/asph_consistency.py --scaled 1.2 [--forms symmetrised_omega grad_h]

instead runs Sod A with both states' densities (so every mass) divided by the
1D lattice bias at that eta and compares it with the exact solution of the
unscaled states (benchmarks/results/asph_consistency_scaled.txt): the check
that dividing rho by the bias is what such a setup gets.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import platform
import tempfile
import time

import numpy as np

from psph.analysis.riemann import RiemannSolution
from psph.analysis.shocktube import (default_window, exact_for_snapshot, l1_errors,
                                     shock_summary)
from psph.io.snapshot import read_snapshot
from psph.kernels import get_kernel
from psph.run import run_scene
from psph.scene import load_scene

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def lattice_omega(eta, dim, kernel="cubic", reach=4):
    """(h / dx, rho / rho_true, Omega) on the infinite unit lattice (dx = 1, m = 1)."""
    k = get_kernel(kernel, dim)
    axis = np.arange(-reach, reach + 1, dtype=float)
    pts = np.stack(np.meshgrid(*[axis] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    r = np.sqrt(np.sum(pts * pts, axis=1))

    def rho(h):
        return float(np.sum(k.w(r, h)))

    h = eta
    for _ in range(200):
        new = eta / rho(h) ** (1.0 / dim)
        if abs(new - h) < 1e-15:
            break
        h = new
    eps = 1e-6 * h
    drho = (rho(h + eps) - rho(h - eps)) / (2 * eps)
    return h, rho(h), 1.0 + h / (dim * rho(h)) * drho


def effective_gas_shock(scene, omega, t):
    """Shock position of the exact solution for gamma_eff = 1 + Omega (gamma - 1)."""
    s, g = scene.setup, scene.eos.gamma
    ge = 1.0 + omega * (g - 1.0)
    sol = RiemannSolution(s.rho_left, 0.0, (ge - 1.0) * s.rho_left * s.u_left,
                          s.rho_right, 0.0, (ge - 1.0) * s.rho_right * s.u_right, ge,
                          x0=s.x_interface)
    return ge, sol.shock_position(t)


def entropy_ratio(snap, first, sol, gamma):
    """Median p / rho^gamma over the left star plateau, over its median in the undisturbed
    left state at t = 0 (1 for an isentropic rarefaction)."""
    w = sol.wave_positions(snap.time)

    def a_of(sn, lo, hi):
        x = sn.fields["position"][:, 0]
        sel = (x > lo) & (x < hi) & ~sn.fields["fixed"].astype(bool)
        rho, u = sn.fields["density"][sel], sn.fields["internal_energy"][sel]
        return float(np.median((gamma - 1.0) * u * rho ** (1.0 - gamma)))

    x0 = snap.scene["setup"]["x_interface"]
    return a_of(snap, w["left_tail"] + 1.0, w["contact"] - 1.5) / a_of(first, x0 - 20, x0 - 5)


def bias_free_l1(snap, sol, bias):
    """L1(rho) with rho / bias against the exact solution (psph compare's norm)."""
    a, b = default_window(snap, sol)
    f = snap.fields
    x, m, rho = f["position"][:, 0], f["mass"], f["density"]
    sel = ~f["fixed"].astype(bool) & (x >= a) & (x <= b)
    ex = sol.sample(x[sel], snap.time)[0]
    mean = float(np.mean(np.abs(sol.sample(np.linspace(a, b, 100001), snap.time)[0])))
    return float(np.sum(m[sel] / rho[sel] * np.abs(rho[sel] / bias - ex)) / ((b - a) * mean))


def run_one(scene_path, form, eta, bias, omega):
    sets = ["kernel.scheme=asph", f"kernel.adaptive_form={form}", f"kernel.eta={eta!r}"]
    scene = load_scene(scene_path, overrides=sets)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.process_time()
        s = run_scene(scene, tmp, progress=False, overwrite=True)
        cpu = time.process_time() - t0
        snap = read_snapshot(s.snapshots[-1])
        first = read_snapshot(s.snapshots[0])
        with open(os.path.join(tmp, "statistics.csv")) as fh:
            last = list(csv.DictReader(fh))[-1]
    sol = exact_for_snapshot(snap)
    err = l1_errors(snap, sol=sol)
    shock = shock_summary(snap, sol)
    ge, predicted = effective_gas_shock(scene, omega, snap.time)
    return {"form": form, "eta": eta, "L1_density": err["density"],
            "L1_internal_energy": err["internal_energy"], "L1_pressure": err["pressure"],
            "L1_velocity": err["velocity"], "shock_exact": shock["exact"],
            "shock_measured": shock["measured"], "shock_offset_h": shock["offset_h"],
            "gamma_eff": ge, "shock_gamma_eff": predicted,
            "entropy_star_left": entropy_ratio(snap, first, sol, scene.eos.gamma),
            "energy_error": float(last["energy_error"]),
            "L1_density_bias_removed": bias_free_l1(snap, sol, bias),
            "steps": s.steps, "cpu_s": cpu}


def scaled_run(scene_path, form, eta, bias):
    """L1 errors of Sod A with rho_left and rho_right divided by ``bias``, against the exact
    solution of the unscaled states."""
    plain = load_scene(scene_path)
    s, g = plain.setup, plain.eos.gamma
    sets = ["kernel.scheme=asph", f"kernel.adaptive_form={form}", f"kernel.eta={eta!r}",
            f"setup.rho_left={s.rho_left / bias!r}", f"setup.rho_right={s.rho_right / bias!r}"]
    with tempfile.TemporaryDirectory() as tmp:
        run = run_scene(load_scene(scene_path, overrides=sets), tmp, progress=False)
        snap = read_snapshot(run.snapshots[-1])
    sol = RiemannSolution(s.rho_left, 0.0, (g - 1.0) * s.rho_left * s.u_left, s.rho_right,
                          0.0, (g - 1.0) * s.rho_right * s.u_right, g, x0=s.x_interface)
    return l1_errors(snap, sol=sol), shock_summary(snap, sol)


def main_scaled(args):
    _, bias, _ = lattice_omega(args.scaled, 1)
    lines = [f"python benchmarks/asph_consistency.py --scene {args.scene} --scaled "
             f"{args.scaled} --forms " + " ".join(args.forms),
             f"densities / {bias:.6f} (the 1D lattice bias at eta {args.scaled}), against the "
             "exact solution of the unscaled states"]
    for form in args.forms:
        err, shock = scaled_run(args.scene, form, args.scaled, bias)
        lines.append(f"{form:17s} eta {args.scaled:.2f}  L1 rho {err['density']:.3e} "
                     f"u {err['internal_energy']:.3e} p {err['pressure']:.3e} "
                     f"v {err['velocity']:.3e}  shock {shock['offset_h']:+.2f} h")
        print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "asph_consistency_scaled.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="jobs/sod_a.toml")
    ap.add_argument("--etas", type=float, nargs="+", default=[1.0, 1.1, 1.2, 1.5])
    ap.add_argument("--forms", nargs="+",
                    default=["symmetrised", "symmetrised_omega", "grad_h"])
    ap.add_argument("--scaled", type=float, default=None, metavar="ETA",
                    help="only the run with the densities divided by the lattice bias")
    args = ap.parse_args(argv)
    if args.scaled is not None:
        return main_scaled(args)
    lines = ["lattice (cubic spline, h from rho h^d = m eta^d): h/dx, rho/rho_true, Omega"]
    lattice = {}
    for eta in sorted(set(args.etas) | {1.0, 1.1, 1.2, 1.3, 1.5, 2.0}):
        cells = []
        for dim in (1, 2, 3):
            h, rho, om = lattice_omega(eta, dim)
            lattice[(eta, dim)] = (h, rho, om)
            cells.append(f"{dim}D {h:.4f} {rho:.5f} {om:.4f}")
        lines.append(f"  eta {eta:.2f}   " + "   ".join(cells))
    print("\n".join(lines), flush=True)
    rows = []
    for form, eta in itertools.product(args.forms, args.etas):
        _, bias, om = lattice[(eta, 1)]
        row = run_one(args.scene, form, eta, bias, om)
        rows.append(row)
        h = load_scene(args.scene).kernel.h
        # gamma_eff is what the A19 form (no Omega) runs; the other forms should not show it
        pred = (f"(gamma_eff {row['gamma_eff']:.4f} predicts "
                f"{(row['shock_gamma_eff'] - row['shock_exact']) / h:+.2f} h)"
                if form == "symmetrised" else f"{'':34s}")
        line = (f"{form:17s} eta {eta:.2f}  L1 rho {row['L1_density']:.3e} "
                f"u {row['L1_internal_energy']:.3e} p {row['L1_pressure']:.3e} "
                f"v {row['L1_velocity']:.3e}  shock {row['shock_offset_h']:+.2f} h {pred}  "
                f"A*/A_L {row['entropy_star_left']:.4f}  dE/E {row['energy_error']:.1e}  "
                f"L1 rho/bias {row['L1_density_bias_removed']:.3e}  "
                f"{row['steps']} steps {row['cpu_s']:.0f} s CPU")
        print(line, flush=True)
        lines.append(line)
    os.makedirs(RESULTS, exist_ok=True)
    meta = {"scene": args.scene, "machine": platform.node(), "python": platform.python_version(),
            "load": os.getloadavg()}
    with open(os.path.join(RESULTS, "asph_consistency.json"), "w") as f:
        json.dump({"meta": meta, "lattice": {f"{e} {d}": v for (e, d), v in lattice.items()},
                   "rows": rows}, f, indent=1)
    with open(os.path.join(RESULTS, "asph_consistency.txt"), "w") as f:
        f.write(f"python benchmarks/asph_consistency.py --scene {args.scene} --etas "
                + " ".join(map(str, args.etas)) + " --forms " + " ".join(args.forms) + "\n"
                + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
