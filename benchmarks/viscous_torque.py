"""The viscous torque of each shear-stress form in a Keplerian shear, against the exact stress.

    .venv/bin/python benchmarks/viscous_torque.py [--quick] [--forms flebbe,direct,central]
                                                  [--kernels cubic,...] [--jitters 0,0.3]

A disc's viscous transport is its torque.  On a periodic 2D lattice of unit
side (``n`` particles per axis, h = 1.2 spacings, perfect or jittered by up
to ``jitter`` spacings per axis) the velocity is the Keplerian shear
v = Omega(r) z x (x - c), Omega = r^-3/2, about the box centre c, and the
kinematic viscosity nu = nu0 (r / r0)^n_nu (n_nu = 0, 1, 1.5; 1.5 is
Shakura-Sunyaev's with a constant c_s).  One force evaluation
(``Simulation.compute_forces``, the scene's density and kernel, physical
viscosity alone) gives each particle's torque m_i (x_i - c) x a_i; the exact
stress sigma_rphi = eta r dOmega/dr, eta = rho0 nu, exerts the azimuthal force
per area

    f_phi = (1/r^2) d/dr (r^3 eta dOmega/dr) = -(3/2) (n_nu + 1/2) rho0 nu0 r0^-n_nu r^(n_nu - 5/2)

(div v = 0, so the trace convention does not enter).  The torque ratio of an
annulus is sum_i m_i (x_i - c) x a_i over sum_i m_i r_i f_phi(r_i) / rho0,
its particles' rate of change of angular momentum against the exact one.
Pair forces inside the annulus cancel in the sum (momentum is exchanged
pairwise), so the ratio measures the angular-momentum flux through its two
rims, which is what moves a disc's mass; one particle's own ratio is noise
on a jittered lattice (the SPH second derivative of a field that is linear
across the kernel), and its spread is printed beside.

Reported per form, kernel and lattice: the ratio of the sin^2-windowed
annulus 0.15 < r < 0.40 (:func:`measure`), for a jittered lattice the mean
over ``--seeds`` realisations and the largest |ratio - 1| of one of them.

Writes ``benchmarks/results/viscous_torque[_quick].{csv,txt}``.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from psph.scene import SceneError, resolve  # noqa: E402
from psph.simulation import Simulation  # noqa: E402

RESULTS = os.path.join(ROOT, "benchmarks", "results")
FORMS = ("flebbe", "direct", "central")
#: label -> [kernel] table; "gasper" is the Shepard-density scheme of the shipped disc
#: scenes, "gasper_paper" the paper's printed form (j != i)
KERNELS = {"cubic": {"type": "cubic"}, "quintic": {"type": "quintic"},
           "wendland_c2": {"type": "wendland_c2"}, "wendland_c4": {"type": "wendland_c4"},
           "gaussian": {"type": "gaussian", "cutoff": 3.0},
           "gasper": {"scheme": "gasper", "cutoff": 3.0},
           "gasper_paper": {"scheme": "gasper_paper", "cutoff": 3.0}}
POWERS = (0.0, 1.0, 1.5)
R0, NU0 = 0.3, 1.0e-3
EDGES = np.linspace(0.15, 0.40, 6)


def shear_scene(form: str, kernel: str, n: int, jitter: float, seed: int = 1,
                h_factor: float = 1.2, eos: str = "isothermal"):
    """The periodic lattice scene of the measurement, physical viscosity alone
    (h = ``h_factor`` spacings; ``eos`` "ideal" keeps the viscous heating in du/dt)."""
    k = dict(KERNELS[kernel], h=h_factor / n)
    raw = {"scene": {"name": "viscous_torque", "dimension": 2, "end_time": 1.0},
           "kernel": k, "boundaries": {"periodic": ["x", "y"]},
           "eos": {"type": eos, "sound_speed": 1.0},
           "physics": {"viscosity": "constant", "nu": NU0, "viscosity_form": form,
                       "artificial_viscosity": "none", "pressure": False},
           "setup": {"kind": "lattice", "n_per_axis": n, "jitter": jitter, "seed": seed}}
    return resolve(raw)


def window(r):
    """sin^2 window over the annulus EDGES[0] < r < EDGES[-1] (0 outside)."""
    x = (r - EDGES[0]) / (EDGES[-1] - EDGES[0])
    return np.where((x > 0) & (x < 1), np.sin(np.pi * x) ** 2, 0.0)


def exact_phi_force(r, power, rho0):
    """f_phi of the exact stress for nu = NU0 (r / R0)^power, Omega = r^-3/2 (per area)."""
    return -1.5 * (power + 0.5) * rho0 * NU0 * R0 ** -power * r ** (power - 2.5)


def measure(form: str, kernel: str, powers, n: int, jitter: float, seed: int = 1,
            frame: float = 0.0, h_factor: float = 1.2):
    """Torque ratios of one force evaluation per power of nu ~ r^power: a dict
    power -> {"total" (the sin^2-windowed annulus, below), "bins", "worst" (sharp
    0.05 annuli), "particle_q10/50/90" (one particle's ratio), "heat_min" (the
    smallest du/dt in the annulus)}.

    "total" weighs each particle's torque by w(r) = sin^2 of the annulus
    (:func:`window`): a pair's torques then cancel up to (w_i - w_j), so the
    disorder noise of the pairs is spread over the whole annulus instead of
    its two rims (on a jittered lattice the sharp bins' flux scatters by 10-40 %
    between realisations, the windowed sum by a few %).
    ``frame``: the angular velocity of a rotating frame subtracted from the
    Keplerian one (the shear is the same; a frame-independent form gives the
    same torque)."""
    sim = Simulation(shear_scene(form, kernel, n, jitter, seed, h_factor, eos="ideal"))
    s = sim.store
    c = np.array([0.5, 0.5])
    d = s["position"][:, :2] - c
    r = np.hypot(d[:, 0], d[:, 1])
    omega = np.where(r > 0, r, 1.0) ** -1.5 - frame
    visc = sim.term("viscosity")
    base = visc._set_nu
    m = s["mass"]
    rho0 = float(m[0]) * n * n  # the lattice's mean density (unit box)
    inside = (r >= EDGES[0]) & (r < EDGES[-1])
    w = window(r)
    out = {}
    for power in powers:
        def set_nu(store, power=power):
            base(store)
            q = store["position"][:, :2] - c
            store["kinematic_viscosity"] = NU0 * (np.hypot(q[:, 0], q[:, 1]) / R0) ** power

        visc._set_nu = set_nu
        s["velocity"][:] = 0.0
        s["velocity"][:, 0] = -omega * d[:, 1]
        s["velocity"][:, 1] = omega * d[:, 0]
        sim.compute_forces()
        a = s["acceleration"]
        torque = m * (d[:, 0] * a[:, 1] - d[:, 1] * a[:, 0])
        exact = m * r * exact_phi_force(r, power, rho0) / rho0
        bins = []
        for lo, hi in zip(EDGES[:-1], EDGES[1:]):
            sel = (r >= lo) & (r < hi)
            bins.append(float(torque[sel].sum() / exact[sel].sum()))
        each = torque[inside] / exact[inside]
        q10, q50, q90 = np.percentile(each, [10, 50, 90])
        out[power] = {"total": float(np.sum(w * torque) / np.sum(w * exact)), "bins": bins,
                      "worst": max(bins, key=lambda b: abs(b - 1.0)),
                      "particle_q10": float(q10), "particle_q50": float(q50),
                      "particle_q90": float(q90), "heat_min": float(s["du_dt"][inside].min())}
    return out


def seed_mean(form, kernel, n, jitter, seeds, h_factor=1.2):
    """power -> (mean of "total" over the lattices of ``seeds``, the largest |total - 1|)."""
    runs = [measure(form, kernel, POWERS, n, jitter, sd, h_factor=h_factor) for sd in seeds]
    return {p: (float(np.mean([r[p]["total"] for r in runs])),
                max(abs(r[p]["total"] - 1.0) for r in runs),
                min(r[p]["heat_min"] for r in runs)) for p in POWERS}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="64 particles per axis instead of 128")
    p.add_argument("--forms", default=",".join(FORMS))
    p.add_argument("--kernels", default=",".join(KERNELS))
    p.add_argument("--jitters", default="0,0.3")
    p.add_argument("--seeds", type=int, default=4, help="jittered lattices per entry")
    args = p.parse_args(argv)
    n = 64 if args.quick else 128
    forms = [f for f in args.forms.split(",") if f]
    kernels = [k for k in args.kernels.split(",") if k]
    jitters = [float(j) for j in args.jitters.split(",") if j]
    for name, allowed, what in ((forms, FORMS, "forms"), (kernels, KERNELS, "kernels")):
        bad = [x for x in name if x not in allowed]
        if bad:
            raise SystemExit(f"viscous_torque.py: error: --{what} {bad[0]!r}: accepted values "
                             f"are {', '.join(allowed)}")
    rows = []
    for form in forms:
        for kernel in kernels:
            for jitter in jitters:
                seeds = range(1, 1 + (args.seeds if jitter else 1))
                try:
                    res = seed_mean(form, kernel, n, jitter, seeds)
                except SceneError as e:
                    res = str(e)
                for power in POWERS:
                    row = {"form": form, "kernel": kernel, "jitter": jitter, "n_nu": power,
                           "seeds": len(seeds)}
                    if isinstance(res, str):
                        row["status"] = "refused by the scene check"
                    else:
                        row.update(status="ok", mean=res[power][0], worst_seed=res[power][1],
                                   heat_min=res[power][2])
                    rows.append(row)
                line = " ".join(f"n={r['n_nu']:.1f} {r['mean']:.3f} (+-{r['worst_seed']:.3f})"
                                if r["status"] == "ok" else r["status"] for r in rows[-3:])
                print(f"{form:7s} {kernel:12s} jitter {jitter:.2f}  {line}", flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    stem = os.path.join(RESULTS, "viscous_torque" + ("_quick" if args.quick else ""))
    cols = ("form", "kernel", "jitter", "n_nu", "seeds", "status", "mean", "worst_seed",
            "heat_min")
    with open(stem + ".csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with open(stem + ".txt", "w") as f:
        f.write(f"torque ratio (SPH / exact), Keplerian shear, nu ~ r^n, {n}^2 lattice, "
                f"h = 1.2 dx, sin^2 window over 0.15 < r < 0.40; jittered: mean of "
                f"{args.seeds} lattices (largest |ratio - 1| of one), "
                f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
        f.write(f"{'form':7s} {'kernel':12s} {'jitter':>6s} " + " ".join(
            f"{'n=' + format(q, '.1f'):>16s}" for q in POWERS) + "\n")
        for i in range(0, len(rows), len(POWERS)):
            sel = rows[i:i + len(POWERS)]
            cells = [f"{r['mean']:.3f} ({r['worst_seed']:.3f})" if r["status"] == "ok"
                     else "refused" for r in sel]
            f.write(f"{sel[0]['form']:7s} {sel[0]['kernel']:12s} {sel[0]['jitter']:6.2f} "
                    + " ".join(f"{c:>16s}" for c in cells) + "\n")
    print(f"wrote {stem}.csv and {stem}.txt")


if __name__ == "__main__":
    main()
