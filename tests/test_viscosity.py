"""Physical viscosity: energy conserved pair by pair, positive heating, the shear force of a sine flow."""
import tomllib

import numpy as np
import pytest

from psph.scene import resolve
from psph.simulation import Simulation


def lattice_scene(form, kernel, eos="ideal"):
    with open("tests/scenes/lattice2d.toml", "rb") as f:
        raw = tomllib.load(f)
    raw["physics"] = {"viscosity": "constant", "nu": 0.01, "viscosity_form": form,
                      "artificial_viscosity": "none", "pressure": False}
    raw["kernel"] = dict(raw["kernel"], type=kernel, cutoff=3.0)
    raw["eos"] = {"type": eos, "sound_speed": 1.0}
    return resolve(raw)


@pytest.mark.parametrize("form", ["direct", "flebbe"])
@pytest.mark.parametrize("kernel", ["cubic", "gaussian", "gasper"])
def test_viscous_work_and_heating_cancel_and_heating_is_positive(form, kernel):
    # given a jittered periodic lattice with random velocities, only viscosity acting
    sim = Simulation(lattice_scene(form, kernel))
    s = sim.store
    rng = np.random.default_rng(2)
    s["velocity"][:, :2] = rng.normal(0.0, 0.1, (s.n, 2))
    sim.compute_forces()
    m = s["mass"]
    work = np.sum(m * np.sum(s["velocity"] * s["acceleration"], axis=1))
    heat = np.sum(m * s["du_dt"])
    # then the kinetic energy lost is the heat gained, to rounding
    assert heat > 0
    assert abs(work + heat) < 1e-12 * heat
    # and momentum is conserved (pair forces are antisymmetric)
    assert np.abs((m[:, None] * s["acceleration"]).sum(axis=0)).max() < 1e-12 * heat
    if form == "direct":
        # every particle heats: each pair's heating is >= 0
        assert s["du_dt"].min() >= 0.0


@pytest.mark.parametrize("kernel", ["cubic", "gaussian"])
def test_sine_shear_flow_decelerates_at_nu_k2(kernel):
    # given v_x = A sin(k y) on the lattice (k = 2 pi / L, 12 particles per wavelength)
    sim = Simulation(lattice_scene("direct", kernel, eos="isothermal"))
    s = sim.store
    k = 2 * np.pi / 1.0
    s["velocity"][:] = 0.0
    s["velocity"][:, 0] = 1e-2 * np.sin(k * s["position"][:, 1])
    sim.compute_forces()
    # then a_x = -nu k^2 v_x: the fitted ratio within 30 % (jittered lattice, h = dx)
    expect = -0.01 * k * k * s["velocity"][:, 0]
    ratio = np.polyfit(expect, s["acceleration"][:, 0], 1)[0]
    assert 0.7 < ratio < 1.3, ratio
