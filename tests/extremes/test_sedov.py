"""A 3D point explosion against the Sedov-Taylor similarity solution.

Given E = 1 released among the 8 particles at the centre of a cold (u = 1e-6)
uniform gas on a 16^3 periodic lattice (jobs/sedov.toml, preset quick: cubic,
h = 1.2 dx), when it runs to t = 0.05, then the shock -- where the radially
binned density falls through half its peak excess -- lies within 2 h of
R(t) = xi0 (E t^2 / rho)^(1/5), energy is conserved and nothing is negative.
The longer runs (20^3, 40^3) are commands in docs/stability.md.
"""
import os

import numpy as np
import pytest

from psph.analysis.sedov import measured_shock_radius, shock_radius, similarity_xi0
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import load_scene

SEDOV = os.path.join(os.path.dirname(__file__), "..", "..", "jobs", "sedov.toml")


@pytest.mark.parametrize("gamma,tabulated", [(5.0 / 3.0, 1.15167), (1.4, 1.03278)])
def test_similarity_xi0_matches_the_tabulated_values(gamma, tabulated):
    # Kamm & Timmes (2007), from the same energy integral by another method
    assert similarity_xi0(gamma) == pytest.approx(tabulated, abs=2e-5)


def test_point_explosion_shock_radius_within_2h_of_the_similarity_solution(tmp_path):
    scene = load_scene(SEDOV, preset="quick")
    summary = run_scene(scene, str(tmp_path / "run"), progress=False)
    last = read_snapshot(summary.snapshots[-1])
    s = scene.setup
    dx = s.length / s.n_per_axis
    assert last.time == pytest.approx(0.05, rel=1e-12)
    exact = shock_radius(s.energy, s.rho, last.time, scene.eos.gamma)
    measured = measured_shock_radius(last["position"], last["density"], [0.5 * s.length] * 3,
                                     s.rho, dx)
    # measured: R = 0.398 against 0.3475, +0.67 h (the smoothed front leans outwards);
    # 2 h = 0.15 is psph's bound
    assert abs(measured - exact) < 2 * scene.kernel.h, (measured, exact)
    assert exact + 2 * scene.kernel.h < 0.5 * s.length  # the shock never met its images
    # energy: measured error -2.5e-4 (the hot centre's first steps)
    assert abs(summary.energy_error) < 1e-3
    assert last["internal_energy"].min() > 0.0 and last["density"].min() > 0.0
    assert np.all(np.isfinite(last["velocity"]))
