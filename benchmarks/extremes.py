"""The figures of docs/stability.md: 1D tubes at the extremes and the 3D point explosion.

    PYTHONPATH=. python benchmarks/extremes.py            # the tubes and the 20^3 explosion
    PYTHONPATH=. python benchmarks/extremes.py --fine     # and the 40^3 explosion (minutes)

Each case is the scene of tests/extremes/test_shock_extremes.py or
test_sedov.py (same settings); for each it prints the L1 density and velocity
errors against the exact solution, the shock offset in h, the minimum density
and internal energy of the moving particles, the energy error, the steps and
the wall time -- or the refusal or stop message.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from psph.analysis.riemann import RiemannSolution
from psph.analysis.sedov import measured_shock_radius, shock_radius
from psph.analysis.shocktube import exact_for_snapshot, l1_errors, measured_shock_position
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import SceneError, load_scene
from psph.simulation import SimulationError

JOBS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "jobs")
QUICK = ["setup.n_particles=501", "kernel.type=gaussian", "kernel.h=0.4"]
G = 1.001


def tube_cases():
    for ratio in (1e4, 1e6, 1e8):
        yield f"p jump {ratio:.0e}, 501", "blast", [*QUICK, f"setup.u_right={0.9 / ratio!r}"]
        yield (f"p jump {ratio:.0e}, 1001", "blast",
               ["setup.n_particles=1001", "kernel.type=gaussian", "kernel.h=0.2",
                f"setup.u_right={0.9 / ratio!r}"])
    yield ("gamma 1.001", "sod_a", [*QUICK, f"eos.gamma={G!r}", f"setup.u_left={1 / (G * (G - 1))!r}",
                                    f"setup.u_right={0.5 / (G * (G - 1))!r}"])
    yield "isothermal", "sod_a", [*QUICK, 'eos.type="isothermal"', "eos.sound_speed=1.0"]
    yield ("Mach 50 streams", "sod_a", [*QUICK, "setup.rho_right=1.0", "setup.u_right=0.9",
                                        "setup.v_left=50.0", "setup.v_right=-50.0",
                                        "scene.end_time=0.4"])
    vac = ["setup.rho_right=1e-6", "setup.u_right=0.9", "scene.end_time=10.0"]
    yield "rho_R 1e-6, gaussian", "sod_a", [*QUICK, *vac]
    yield "rho_R 1e-6, cubic", "sod_a", [*QUICK, "kernel.type=cubic", *vac]
    for r in (0.25, 0.5, 1, 2, 4, 8):
        for k in ("cubic", "gaussian"):
            n_fixed = max(5, int(np.ceil(2 * r)))
            yield (f"h = {r:g} dx, {k}", "sod_a",
                   ["setup.n_particles=501", f"kernel.type={k}", f"kernel.h={0.2 * r!r}",
                    f"setup.n_fixed={n_fixed}"])
        if r >= 4:
            yield (f"h = {r:g} dx, gaussian, n_fixed 5", "sod_a",
                   ["setup.n_particles=501", "kernel.type=gaussian", f"kernel.h={0.2 * r!r}"])


def exact(last):
    s = last.scene["setup"]
    if last.scene["eos"]["type"] == "isothermal":
        c2 = last.scene["eos"]["sound_speed"] ** 2
        return RiemannSolution(s["rho_left"], 0.0, c2 * s["rho_left"], s["rho_right"], 0.0,
                               c2 * s["rho_right"], 1.0 + 1e-6, x0=s["x_interface"])
    return exact_for_snapshot(last)


def run_tube(label, scene, sets):
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_scene(load_scene(os.path.join(JOBS, f"{scene}.toml"), overrides=sets),
                                tmp, progress=False)
            last = read_snapshot(summary.snapshots[-1])
    except (SceneError, SimulationError) as exc:
        return f"{label:34} {type(exc).__name__}: {str(exc)[:160]}"
    sol = exact(last)
    err = l1_errors(last, sol=sol)
    try:
        off = (measured_shock_position(last, sol) - sol.shock_position(last.time)) \
            / last.scene["kernel"]["h"]
    except ValueError:
        off = float("nan")
    moving = ~last["fixed"]
    return (f"{label:34} L1 rho {err['density']:.4f} v {err['velocity']:.4f}  shock {off:+.2f} h"
            f"  min rho {last['density'][moving].min():.3g} u "
            f"{last['internal_energy'][moving].min():.3g}  dE/E {summary.energy_error:.1e}"
            f"  {summary.steps} steps {time.perf_counter() - t0:.1f} s")


def run_sedov(preset):
    t0 = time.perf_counter()
    scene = load_scene(os.path.join(JOBS, "sedov.toml"), preset=preset)
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_scene(scene, tmp, progress=False)
        last = read_snapshot(summary.snapshots[-1])
    s = scene.setup
    exact_r = shock_radius(s.energy, s.rho, last.time, scene.eos.gamma)
    r = measured_shock_radius(last["position"], last["density"], [0.5 * s.length] * 3, s.rho,
                              s.length / s.n_per_axis)
    return (f"{'Sedov ' + str(s.n_per_axis) + '^3':34} R {r:.4f} exact {exact_r:.4f}  "
            f"{(r - exact_r) / scene.kernel.h:+.2f} h  dE/E {summary.energy_error:.1e}  "
            f"{summary.steps} steps {time.perf_counter() - t0:.1f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fine", action="store_true", help="also the 40^3 point explosion")
    args = ap.parse_args(argv)
    for label, scene, sets in tube_cases():
        print(run_tube(label, scene, sets), flush=True)
    for preset in ("quick", None) + (("fine",) if args.fine else ()):
        print(run_sedov(preset), flush=True)


if __name__ == "__main__":
    sys.exit(main())
