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


def test_a_particle_without_viscosity_of_its_own_is_as_stiff_as_its_pairs():
    # given two particles 0.5 h apart, one with nu = 0 (as below viscosity_min_neighbours)
    # and one with nu = 1: the pair's friction K_ij = m F (eta_i + eta_j) / (2 rho_i rho_j)
    # acts on both
    from psph.kernels import get_kernel
    from psph.neighbours import build_cell_grid
    from psph.physics.density import NOTHING_KEPT
    from psph.physics.viscosity import direct_viscous_forces

    k = get_kernel("gasper", 3, 4.0)
    h = 0.1
    pos = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    grid = build_cell_grid(pos, np.arange(2), k.support * h, 3)
    o = grid.order
    vel = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])[o]
    nu = np.array([0.0, 1.0])[o]
    ones = np.ones(2)
    acc, heat, rate = direct_viscous_forces(
        np.arange(2), np.ascontiguousarray(pos[o]), np.ascontiguousarray(vel), ones,
        ones * h, ones, np.ascontiguousarray(nu), grid.cell_coord, grid.cell_start, grid.dims,
        grid.offsets, k.code, 3, k.norm, k.support, 5.0 / 3.0, 5.0 / 3.0, *NOTHING_KEPT)
    # then both get the same rate, the pair's (the limit C_visc / rate binds both), where
    # a limit from the particle's own nu left the nu = 0 one without any
    assert rate[0] > 0 and rate[0] == rate[1]
    # and the shear friction damps their relative velocity at (5/3) (K_01 + K_10) = the
    # sum of their rates times 5/3: one explicit step of C_visc / rate (0.125) keeps it
    # well inside stability (|1 - 2 (5/3) 0.125| < 1)
    w_rate = -(acc[1, 1] - acc[0, 1]) / (vel[1, 1] - vel[0, 1])
    assert abs(w_rate - 5.0 / 3.0 * (rate[0] + rate[1])) < 1e-12 * w_rate


def test_direct_viscosity_reading_the_density_pass_rows_keeps_every_bit(
        with_and_without_kept_rows):
    # given the quick viscous disc (GASPHER, direct Navier-Stokes viscosity, injection,
    # accretion), when it runs 30 steps with the density pass's rows read by the force and
    # viscosity passes and with nothing kept (each pass selecting its own rows)
    import os

    from psph.scene import load_scene

    scene = os.path.join(os.path.dirname(__file__), "..", "jobs", "disc_viscous.toml")
    kept, plain = with_and_without_kept_rows(lambda: Simulation(load_scene(scene, "quick")),
                                             30)
    # then the particles and every field the viscosity feeds are the same to the last bit
    assert kept.n == plain.n > 0
    for name in ("ids", "position", "velocity", "internal_energy", "acceleration", "du_dt"):
        assert kept[name].tobytes() == plain[name].tobytes(), name


def test_flebbe_viscosity_reading_the_density_pass_rows_keeps_every_bit(
        with_and_without_kept_rows):
    # given the quick viscous disc in the Flebbe stress form (velocity gradient and stress
    # force passes; the quick ring's supports hold more than the kept rows' budget), when
    # it runs 30 steps with and without the density pass's rows kept
    import os

    from psph.scene import load_scene

    scene = os.path.join(os.path.dirname(__file__), "..", "jobs", "disc_viscous.toml")
    kept, plain = with_and_without_kept_rows(
        lambda: Simulation(load_scene(scene, "quick", ["physics.viscosity_form=flebbe"])), 30)
    # then the gradient-fed fields are the same to the last bit
    for name in ("position", "velocity", "internal_energy", "acceleration",
                 "velocity_gradient", "viscous_stress"):
        assert kept[name].tobytes() == plain[name].tobytes(), name
