"""The B4 ring initial conditions (psph.setups.ring) and the shipped scene jobs/ring.toml."""
import math
import pathlib
import tomllib

import numpy as np
import pytest

from psph.analysis.ring import ring_l1_error, ring_window, tau_of_time
from psph.scene import SCHEMA, SceneError, resolve
from psph.setups import SETUPS, build_initial_conditions
from psph.setups import ring as ring_setup

SCENE = pathlib.Path(__file__).resolve().parents[1] / "jobs" / "ring.toml"


def ring_scene(**setup):
    return resolve({
        "scene": {"name": "ring", "dimension": 2, "end_time": 1.0},
        "kernel": {"h": 0.09},
        "eos": {"type": "isothermal", "sound_speed": 0.05},
        "physics": {"pressure": False},
        "setup": {"kind": "ring", "n": 4000, **setup},
    })


def test_ring_is_registered():
    assert SETUPS["ring"] is ring_setup


def test_build_is_deterministic_and_the_seed_changes_it():
    a = build_initial_conditions(ring_scene()).arrays
    b = build_initial_conditions(ring_scene()).arrays
    c = build_initial_conditions(ring_scene(seed=2)).arrays
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert not np.array_equal(a["position"], c["position"])


@pytest.mark.parametrize("n, tol", ((4000, 0.05), (40000, 0.016)))
def test_radii_follow_the_exact_profile_at_tau0(n, tol):
    # tol = 1.6 x the expected counting-noise L1 (0.032 and 0.010, tests/test_ring_solution.py)
    ic = build_initial_conditions(ring_scene(n=n))
    pos, m = ic.arrays["position"], ic.arrays["mass"]
    r = np.hypot(pos[:, 0], pos[:, 1])
    r_in, r_out = ring_window(0.018, fraction=1e-4)
    assert r.min() >= r_in and r.max() <= r_out
    assert np.all(pos[:, 2] == 0)
    assert m.sum() == pytest.approx(1e-10, rel=1e-12) and np.all(m == m[0])
    assert ring_l1_error((pos, m), 0.018, mass=1e-10) <= tol
    # and the box is the stated square around it
    half = 1.25 * r_out
    np.testing.assert_allclose(ic.box_lo, [-half, -half, 0.0], rtol=1e-12)
    np.testing.assert_allclose(ic.box_hi, [half, half, 0.0], rtol=1e-12)


def test_velocities_are_circular_keplerian_counter_clockwise():
    a = build_initial_conditions(ring_scene(central_mass=2.0)).arrays
    x, v = a["position"][:, :2], a["velocity"]
    r = np.hypot(x[:, 0], x[:, 1])
    speed = np.hypot(v[:, 0], v[:, 1])
    np.testing.assert_allclose(speed**2 * r, 2.0, rtol=1e-12)
    assert np.max(np.abs(np.sum(x * v[:, :2], axis=1)) / (r * speed)) < 1e-12
    assert np.all(x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0] > 0)
    assert np.all(v[:, 2] == 0)


def test_smoothing_length_internal_energy_ids():
    a = build_initial_conditions(ring_scene(sound_speed=0.05)).arrays
    assert np.all(a["smoothing_length"] == 0.09)
    assert np.all(a["internal_energy"] == 0.05**2)
    assert np.array_equal(a["ids"], np.arange(4000)) and not a["fixed"].any()


def test_scenes_the_ring_cannot_run_are_refused():
    with pytest.raises(SceneError, match="two-dimensional"):
        resolve({"scene": {"name": "r", "dimension": 3, "end_time": 1.0}, "kernel": {"h": 0.09},
                 "setup": {"kind": "ring"}})
    with pytest.raises(SceneError, match="free edges"):
        resolve({"scene": {"name": "r", "dimension": 2, "end_time": 1.0}, "kernel": {"h": 0.09},
                 "boundaries": {"periodic": ["x"]}, "setup": {"kind": "ring"}})
    with pytest.raises(SceneError, match=r"sound_speed = 0.05 differs from \[eos\]"):
        resolve({"scene": {"name": "r", "dimension": 2, "end_time": 1.0}, "kernel": {"h": 0.09},
                 "eos": {"type": "isothermal", "sound_speed": 0.1}, "setup": {"kind": "ring"}})


def test_check_compares_nu_and_central_mass_with_the_simulated_physics():
    # the [physics] nu and [gravity] keys come with the viscosity and gravity terms;
    # check() reads them when present
    d = ring_scene().to_dict()
    assert ring_setup.check(d) is None
    d["physics"] |= {"viscosity": "constant", "nu": 0.005}
    assert "differs from the simulated [physics] nu" in ring_setup.check(d)
    d["physics"]["nu"] = 0.0045
    d["gravity"] = {"kind": "point_mass", "mass": 1.5}
    assert "differs from [gravity] mass" in ring_setup.check(d)
    d["gravity"]["mass"] = 1.0
    assert ring_setup.check(d) is None


def shipped_scene():
    """jobs/ring.toml as raw TOML, less the keys psph.scene does not know yet."""
    raw = tomllib.loads(SCENE.read_text())
    if "gravity" not in SCHEMA:
        raw.pop("gravity")
    raw["physics"] = {k: v for k, v in raw["physics"].items() if k in SCHEMA["physics"]}
    return raw


def test_shipped_scene_is_the_papers_ring_and_ends_at_tau_0_05():
    raw = tomllib.loads(SCENE.read_text())
    s, h, cs = raw["setup"], raw["kernel"]["h"], raw["eos"]["sound_speed"]
    assert (s["n"], h, cs, s["tau0"], s["r0"]) == (40000, 0.09, 0.05, 0.018, 1.0)
    assert s["ring_mass"] == pytest.approx(40000 * 2.5e-15, rel=1e-12)
    assert s["nu"] == raw["physics"]["nu"] == pytest.approx(cs * h, rel=1e-12)
    assert raw["gravity"] == {"kind": "point_mass", "mass": s["central_mass"]}
    assert tau_of_time(raw["scene"]["end_time"], s["nu"], s["r0"], s["tau0"]) == \
        pytest.approx(0.05, rel=1e-12)
    assert raw["physics"]["pressure"] is False
    assert (raw["physics"]["alpha"], raw["physics"]["beta"]) == (1.0, 2.0)


@pytest.mark.parametrize("preset, n", ((None, 40000), ("quick", 4000)))
def test_shipped_scene_validates_and_builds(preset, n):
    scene = resolve(shipped_scene(), str(SCENE), preset=preset)
    ic = build_initial_conditions(scene)
    assert ic.n == n
    assert ic.arrays["mass"].sum() == pytest.approx(1e-10, rel=1e-12)
    assert math.isclose(ic.arrays["smoothing_length"][0], 0.09)
