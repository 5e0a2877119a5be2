"""next_dt and the equations of state in a run, against numbers worked out by hand.

Given the tests' 2D periodic lattice without jitter (a uniform gas, h = 0.08,
rho = 1, u = 1, moving in bulk at (0.3, -0.2)), no pair approaches another
and every force cancels, so the signal speed is c (1 + 1.2 alpha) (docs/method.md)
and the global step is dt = min(courant h / v_sig, dt_max).  The run's
statistics and snapshots must say exactly that.
"""
import math
import tomllib

import numpy as np
import pytest

from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics
from psph.run import run_scene
from psph.scene import resolve

H, COURANT = 0.08, 0.3


def lattice(eos, alpha=1.0, dt_max=None):
    with open("tests/scenes/lattice2d.toml", "rb") as f:
        raw = tomllib.load(f)
    raw["setup"]["jitter"] = 0.0
    raw["scene"]["statistics_every"] = 1
    raw["eos"] = eos
    raw["physics"] = {"alpha": alpha}
    if dt_max is not None:
        raw["time"] = {"dt_max": dt_max}
    return resolve(raw)


IDEAL_C = math.sqrt(5.0 / 3.0 * (5.0 / 3.0 - 1.0) * 1.0)     # c^2 = gamma (gamma - 1) u


@pytest.mark.parametrize("eos,alpha,dt_max,dt", [
    # courant h / (c (1 + 1.2 alpha)): 0.024 / (1.0540926 * 2.2) = 0.0103492723
    ({"type": "ideal"}, 1.0, None, COURANT * H / (IDEAL_C * 2.2)),
    ({"type": "ideal"}, 0.5, None, COURANT * H / (IDEAL_C * 1.6)),
    # the isothermal sound speed is the scene's, whatever u: 0.024 / (2 * 2.2)
    ({"type": "isothermal", "sound_speed": 2.0}, 1.0, None, COURANT * H / 4.4),
    ({"type": "ideal"}, 1.0, 0.004, 0.004),
])
def test_the_global_step_of_a_uniform_gas(tmp_path, eos, alpha, dt_max, dt):
    # given the uniform lattice, when it runs 5 steps
    summary = run_scene(lattice(eos, alpha, dt_max), str(tmp_path / "run"), steps=5,
                        progress=False)
    stats = read_statistics(str(tmp_path / "run" / "statistics.csv"))
    # then every step is dt (the forces cancel to ~1e-13, far below the force limit)
    assert np.allclose(stats["dt"][1:], dt, rtol=1e-12, atol=0)
    assert summary.time == pytest.approx(5 * dt, rel=1e-12)


@pytest.mark.parametrize("eos,pressure_over_rho", [
    ({"type": "ideal"}, (5.0 / 3.0 - 1.0) * 1.0),               # p = (gamma - 1) rho u
    ({"type": "isothermal", "sound_speed": 2.0}, 4.0),          # p = c^2 rho
])
def test_pressure_of_each_equation_of_state_in_a_run(tmp_path, eos, pressure_over_rho):
    # given the uniform lattice, when it runs 3 steps, then its snapshot's p / rho is the EOS's
    summary = run_scene(lattice(eos), str(tmp_path / "run"), steps=3, progress=False)
    last = read_snapshot(summary.snapshots[-1])
    assert np.allclose(last["pressure"] / last["density"], pressure_over_rho, rtol=1e-12)
    # the summation density of the uniform lattice is 0.99984 (cubic spline at h = 0.96 dx)
    assert np.allclose(last["density"], 0.99984163, rtol=1e-7)
    # and u does not change: no pair approaches, no pdV work in a uniform gas
    assert np.allclose(last["internal_energy"], 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("energy", [0.0, 0.3])
def test_the_one_pass_step_limit_is_the_array_expressions_to_the_bit(energy):
    # given particles with every kind of entry: zero signal speeds, zero accelerations,
    # walls, u = 0 and du/dt = 0, and large positive values
    from psph.integrate import courant_force_energy_dt

    rng = np.random.default_rng(5)
    n = 4000
    h = rng.uniform(0.01, 0.1, n)
    vs = rng.uniform(0.0, 3.0, n) * (rng.random(n) > 0.1)
    acc = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 3, (n, 1))
    acc[rng.random(n) < 0.1] = 0.0
    fixed = rng.random(n) < 0.05
    u = rng.uniform(0.0, 2.0, n) * (rng.random(n) > 0.1)
    du = rng.normal(size=n) * (rng.random(n) > 0.1)
    courant, force, dt_max = 0.3, 0.25, 1.0
    # when the step limit is taken in one pass and by the array expressions it replaced
    got = courant_force_energy_dt(dt_max, h, vs, acc, fixed, u, du, courant, force, energy)
    with np.errstate(divide="ignore"):
        want = min(dt_max, float(np.min(courant * h / vs)))
        amag = np.sqrt(np.sum(acc ** 2, axis=1))[~fixed]
        want = min(want, float(np.min(force * np.sqrt(h[~fixed] / amag))))
        hot = (np.abs(du) > 0) & (u > 0)
        if energy > 0:
            want = min(want, float(np.min(energy * u[hot] / np.abs(du)[hot])))
    # then the two agree to the bit, and the step is below dt_max (a criterion bites)
    assert got == want and got < dt_max
    # and a wall's acceleration does not limit the step
    fixed_all = np.ones(n, dtype=bool)
    no_vs = np.zeros(n)
    assert courant_force_energy_dt(dt_max, h, no_vs, acc, fixed_all, u, du, courant, force,
                                   0.0) == dt_max
