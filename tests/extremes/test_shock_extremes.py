"""1D shock tubes at the extremes, against the exact Riemann solution.

Given the tube of jobs/sod_a.toml or jobs/blast.toml pushed to an extreme --
pressure jumps of 1e4 to 1e8, gamma = 1.001, an isothermal gas, colliding
Mach-50 streams, a right state of density 1e-6, h from 0.25 to 8 spacings --
when it runs to its end time, then no density or internal energy is negative
and the L1 density error (psph.analysis.shocktube.l1_errors: relative to the
mean exact density in the window around the waves) is within the stated
bound; or the scene is refused, or the run stopped, with a message that says
what to change.  Each bound is the measured figure (docs/stability.md, where
each is listed with the command that measured it) with a margin of 1.5-2 for
the rounding and numba versions of other machines: the runs are deterministic.
"""
import os
import re

import numpy as np
import pytest

from psph.analysis.riemann import RiemannSolution
from psph.analysis.shocktube import exact_for_snapshot, l1_errors, measured_shock_position
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import SceneError, load_scene
from psph.simulation import SimulationError

JOBS = os.path.join(os.path.dirname(__file__), "..", "..", "jobs")
#: 501 particles on [0, 100] (dx = 0.2), the Gaussian at h = 2 dx
QUICK = ["setup.n_particles=501", "kernel.type=gaussian", "kernel.h=0.4"]


def run_tube(tmp_path, scene, *sets):
    summary = run_scene(load_scene(os.path.join(JOBS, f"{scene}.toml"), overrides=sets),
                        str(tmp_path / "run"), progress=False)
    last = read_snapshot(summary.snapshots[-1])
    assert last.time == pytest.approx(last.scene["scene"]["end_time"], rel=1e-12)
    return summary, last


def assert_positive(last):
    moving = ~last["fixed"]
    assert np.all(np.isfinite(last["density"])) and np.all(np.isfinite(last["velocity"]))
    assert last["density"][moving].min() > 0.0
    assert last["internal_energy"][moving].min() > 0.0


def shock_offset_h(last, sol):
    return (measured_shock_position(last, sol) - sol.shock_position(last.time)) \
        / last.scene["kernel"]["h"]


@pytest.mark.parametrize("ratio", [1e4, 1e6, 1e8])
def test_pressure_jumps_of_1e4_to_1e8(tmp_path, ratio):
    # given the blast-wave tube (equal densities) with p_L / p_R = ratio, 501 particles,
    # Gaussian h = 2 dx, to t = 42 (the shock at x = 75)
    summary, last = run_tube(tmp_path, "blast", *QUICK, f"setup.u_right={0.9 / ratio!r}")
    # then the cold gas is never cooled below its initial state, and nothing is negative
    assert_positive(last)
    assert last["internal_energy"][~last["fixed"]].min() > 0.99 * 0.9 / ratio
    # and density, shock and energy follow the exact solution: measured L1 0.0238,
    # shock +0.10 h, energy error 2.6e-7 at every ratio (the shock is already strong at 1e4:
    # its Mach number grows with sqrt(ratio) but the jump saturates at (gamma+1)/(gamma-1))
    sol = exact_for_snapshot(last)
    assert l1_errors(last, sol=sol)["density"] < 0.04
    assert abs(shock_offset_h(last, sol)) < 1.0
    assert abs(summary.energy_error) < 1e-5


def test_gamma_close_to_one(tmp_path):
    # given the Sod states of sod_a with gamma = 1.001 and c_L = 1 (u_L = 1 / (g (g - 1)))
    g = 1.001
    summary, last = run_tube(tmp_path, "sod_a", *QUICK, f"eos.gamma={g!r}",
                             f"setup.u_left={1 / (g * (g - 1))!r}",
                             f"setup.u_right={0.5 / (g * (g - 1))!r}")
    assert_positive(last)
    # measured L1 0.0135, shock -0.33 h, energy error 6e-10
    sol = exact_for_snapshot(last)
    assert l1_errors(last, sol=sol)["density"] < 0.025
    assert abs(shock_offset_h(last, sol)) < 1.0
    assert abs(summary.energy_error) < 1e-6


def test_isothermal_tube(tmp_path):
    # given the Sod densities (1 and 1/3) with the isothermal equation of state, c = 1
    summary, last = run_tube(tmp_path, "sod_a", *QUICK, 'eos.type="isothermal"',
                             "eos.sound_speed=1.0")
    assert_positive(last)
    # then density and velocity follow the isothermal Riemann solution, the gamma -> 1
    # limit of the ideal one (p = c^2 rho on both sides; gamma = 1 + 1e-6 changes the
    # exact density by ~1e-6, far below the bound)
    s = last.scene["setup"]
    sol = RiemannSolution(s["rho_left"], 0.0, s["rho_left"], s["rho_right"], 0.0,
                          s["rho_right"], 1.0 + 1e-6, x0=s["x_interface"])
    err = l1_errors(last, sol=sol)
    # measured L1: density 0.0065, velocity 0.0177
    assert err["density"] < 0.012 and err["velocity"] < 0.03
    assert abs(shock_offset_h(last, sol)) < 1.0


def test_colliding_mach_50_streams(tmp_path):
    # given two equal gases (c = 1) meeting at +-50: two strong shocks move out at ~17,
    # to t = 0.4 (the streams' tails leave the walls at 50, far outside the window)
    summary, last = run_tube(tmp_path, "sod_a", *QUICK, "setup.rho_right=1.0",
                             "setup.u_right=0.9", "setup.v_left=50.0", "setup.v_right=-50.0",
                             "scene.end_time=0.4")
    assert_positive(last)
    # measured L1 0.0616, shock +0.41 h, energy error 2.5e-6
    sol = exact_for_snapshot(last)
    assert sol.left_wave == sol.right_wave == "shock"
    assert l1_errors(last, sol=sol)["density"] < 0.1
    assert abs(shock_offset_h(last, sol)) < 1.0
    assert abs(summary.energy_error) < 1e-4


def test_expansion_towards_near_vacuum(tmp_path):
    # given a right state of density 1e-6 (same temperature), to t = 10
    summary, last = run_tube(tmp_path, "sod_a", *QUICK, "setup.rho_right=1e-6",
                             "setup.u_right=0.9", "scene.end_time=10.0")
    # then no floor is needed: measured minimum density 9.98e-7, internal energy 0.026
    assert_positive(last)
    # and the left rarefaction, which holds the mass, follows the exact solution
    # (measured L1 0.081: the light particles' velocities are far off, L1 0.59)
    assert l1_errors(last)["density"] < 0.12
    assert abs(summary.energy_error) < 1e-5
    # with the cubic spline the fastest light particle outruns its neighbours: the run
    # stops, naming it (measured at t = 3.64); free-edge flows opt out by 'ballistic'
    with pytest.raises(SimulationError, match=r"particle id \d+ at \[\S+\] has 0 neighbour\(s\) "
                       r"within the kernel support 0.8 at t = "):
        run_scene(load_scene(os.path.join(JOBS, "sod_a.toml"),
                             overrides=[*QUICK, "kernel.type=cubic", "setup.rho_right=1e-6",
                                        "setup.u_right=0.9", "scene.end_time=10.0"]),
                  str(tmp_path / "cubic"), progress=False)


# h / dx -> (kernel -> measured L1 density of the 501-particle Sod tube, or the refusal)
H_RANGE = {
    0.25: {"cubic": "has 0 neighbour(s) within the kernel support",
           "gaussian": "has 0 neighbour(s) within the kernel support"},
    0.5: {"cubic": "has 0 neighbour(s) within the kernel support",
          "gaussian": "of its density from its own self term"},
    1: {"cubic": 0.112, "gaussian": 0.0669},
    2: {"cubic": 0.0178, "gaussian": 0.0076},
    4: {"cubic": 0.0141, "gaussian": 0.0153},  # n_fixed = 8
    8: {"cubic": 0.0265, "gaussian": 0.0288},  # n_fixed = 16
}


@pytest.mark.parametrize("kernel", ["cubic", "gaussian"])
@pytest.mark.parametrize("h_over_dx", sorted(H_RANGE))
def test_smoothing_lengths_from_a_quarter_to_eight_spacings(tmp_path, h_over_dx, kernel):
    # given the 501-particle Sod tube (dx = 0.2) with h = h_over_dx dx and walls of 2 h
    n_fixed = max(5, int(np.ceil(2 * h_over_dx)))
    sets = ["setup.n_particles=501", f"kernel.type={kernel}", f"kernel.h={0.2 * h_over_dx!r}",
            f"setup.n_fixed={n_fixed}"]
    expected = H_RANGE[h_over_dx][kernel]
    if isinstance(expected, str):
        # then a kernel that does not sample its neighbours is refused before the first step
        with pytest.raises(SimulationError, match=re.escape(expected)):
            run_tube(tmp_path, "sod_a", *sets)
        return
    summary, last = run_tube(tmp_path, "sod_a", *sets)
    assert_positive(last)
    # then it runs to the end within 1.5 times the measured L1 (h = dx is the paper's
    # layout, 2-3 neighbours a side: poor but bounded, docs/accuracy.md)
    assert l1_errors(last)["density"] < 1.5 * expected


def test_walls_thinner_than_2h_are_refused():
    # the Gaussian at h = 4 dx pushed a particle through the 5-particle wall (x = -3.3)
    with pytest.raises(SceneError, match=r"n_fixed = 5 makes walls 1 thick, less than 2 h = "
                                         r"1.6: gas leaks through them; set n_fixed >= 8"):
        load_scene(os.path.join(JOBS, "sod_a.toml"),
                   overrides=["setup.n_particles=501", "kernel.h=0.8"])
