"""The binary's corotating frame: Jacobi constant, L1 at rest, Coriolis does no work, scene checks."""
import numpy as np
import pytest

from psph.integrate import kick_velocity
from psph.physics.gravity import BinaryGravity, lagrange_l1, roche_potential
from psph.scene import SceneError, load_scene
from psph.simulation import Simulation

DISC = "jobs/disc_viscous.toml"


def leapfrog(pos, vel, gravity, dt, steps):
    """KDK with the Coriolis kick, the scheme of psph.integrate, on bare arrays."""
    acc = np.zeros_like(pos)
    gravity.external(None, pos, acc)
    for _ in range(steps):
        vel = kick_velocity(vel, acc, 1.0, 0.5 * dt)
        pos = pos + vel * dt
        acc = np.zeros_like(pos)
        gravity.external(None, pos, acc)
        vel = kick_velocity(vel, acc, 1.0, 0.5 * dt)
    return pos, vel


def jacobi(pos, vel, m1):
    return 0.5 * np.sum(vel * vel, axis=1) + roche_potential(pos, m1)


def test_l1_is_where_the_effective_force_vanishes():
    # given equal masses, L1 is half way; for m1 = 0.8 it moves towards the secondary
    assert lagrange_l1(0.5) == pytest.approx(0.5, abs=1e-14)
    for m1 in (0.3, 0.5, 0.8):
        g = BinaryGravity(m1)
        acc = np.zeros((1, 3))
        g.external(None, np.array([[g.x_l1, 0.0, 0.0]]), acc)
        assert np.abs(acc).max() < 1e-13


def test_jacobi_constant_of_ballistic_particles_over_10_orbits():
    # given 64 particles on prograde orbits about the primary, pressure off
    rng = np.random.default_rng(3)
    m1 = 0.5
    g = BinaryGravity(m1)
    r = rng.uniform(0.1, 0.18, 64)  # well inside the lobe: regular orbits
    phi = rng.uniform(0, 2 * np.pi, 64)
    pos = np.stack((r * np.cos(phi), r * np.sin(phi), rng.uniform(-0.02, 0.02, 64)), axis=1)
    vk = np.sqrt(m1 / r)
    # circular about the primary in the inertial frame, minus the frame's rotation
    vel = np.stack((-np.sin(phi) * (vk - r), np.cos(phi) * (vk - r), np.zeros(64)), axis=1)
    c0 = jacobi(pos, vel, m1)
    # when integrated for 10 orbital periods
    dt = 3e-4
    pos, vel = leapfrog(pos, vel, g, dt, int(round(20 * np.pi / dt)))
    # then each particle's Jacobi constant is kept to 1e-6 relative
    err = np.abs(jacobi(pos, vel, m1) - c0) / np.abs(c0)
    assert err.max() < 1e-6, err.max()


def test_a_particle_at_rest_at_l1_stays_there_for_an_orbit():
    g = BinaryGravity(0.5)
    pos = np.array([[g.x_l1, 0.0, 0.0]])
    pos, vel = leapfrog(pos, np.zeros((1, 3)), g, 1e-3, int(round(2 * np.pi / 1e-3)))
    assert np.abs(pos[0] - [g.x_l1, 0, 0]).max() < 1e-8


def test_coriolis_kick_does_no_work():
    # given velocities and no other force, many Coriolis kicks keep |v| to rounding
    rng = np.random.default_rng(1)
    v = rng.normal(size=(100, 3))
    speed = np.linalg.norm(v, axis=1)
    for _ in range(10000):
        v = kick_velocity(v, np.zeros_like(v), 1.0, 0.01)
    assert np.abs(np.linalg.norm(v, axis=1) / speed - 1).max() < 1e-12
    # and with a force, the kinetic energy changes by exactly tau a.(v + v')/2
    v0 = rng.normal(size=(100, 3))
    a = rng.normal(size=(100, 3))
    v1 = kick_velocity(v0, a, 1.0, 0.05)
    dke = 0.5 * np.sum(v1 * v1 - v0 * v0, axis=1)
    work = 0.05 * np.sum(a * 0.5 * (v0 + v1), axis=1)
    assert np.abs(dke - work).max() < 1e-14


def test_simulation_keeps_the_jacobi_constant_of_isolated_particles():
    # given the disc scene with no injection and a few isolated (ballistic) particles
    sc = load_scene(DISC, "quick", ["injection.enabled=false", "physics.pressure=false",
                                    "physics.artificial_viscosity='none'", "time.dt_max=1e-3",
                                    "physics.viscosity='none'"])
    from psph.particles import ParticleStore
    r = np.array([0.15, 0.2, 0.25, 0.3])
    pos = np.stack((r, np.zeros(4), np.zeros(4)), axis=1)
    vel = np.stack((np.zeros(4), np.sqrt(0.5 / r) - r, np.zeros(4)), axis=1)
    store = ParticleStore.from_arrays({
        "position": pos, "velocity": vel, "mass": np.full(4, 1e-6),
        "internal_energy": np.full(4, 1e-4), "smoothing_length": np.full(4, 1e-3),
        "ids": np.arange(4), "fixed": np.zeros(4, bool)})
    sim = Simulation(sc, store=store, box=(-0.6 * np.ones(3), 0.6 * np.ones(3)))
    c0 = jacobi(sim.store["position"], sim.store["velocity"], 0.5)
    # when stepped for one orbit
    while sim.time < 2 * np.pi:
        sim.step()
    # then (isolated particles feel gravity alone) the Jacobi constant holds to 1e-5
    c1 = jacobi(sim.store["position"], sim.store["velocity"], 0.5)
    assert np.abs(c1 / c0 - 1).max() < 1e-5
    assert sim.store.n == 4


@pytest.mark.parametrize("override, words", [
    ("gravity.m1=-1.0", "m1 = -1.0"),
    ("boundaries.accretion_radius=0.55", "inside the primary's Roche lobe"),
    ("boundaries.outer_radius=1.2", "the secondary sits at distance 1"),
    ("injection.aperture=115.0", "outside the primary's Roche lobe"),
    ("injection.length=0.6", "injection] length"),
])
def test_bad_disc_input_is_refused_with_the_key_named(override, words):
    with pytest.raises(SceneError) as e:
        load_scene(DISC, "quick", [override])
    assert words in str(e.value)
    assert "\n" not in str(e.value)


def test_the_run_summary_prints_physical_and_code_units(tmp_path):
    from psph.run import run_scene
    summary = run_scene(load_scene(DISC, "quick"), str(tmp_path / "d"), steps=3, progress=False)
    text = summary.text()
    # v0 = sqrt(G 2 Msun / 1e11 cm) = 515 km/s; 130 km/s = 0.2523 v0; 1e4 K = u 4.665e-4
    assert "v0 = 515.2 km/s" in text and "130 km/s = 0.2523" in text
    assert "10000 K = u 0.0004665" in text
    assert "momentum not conserved (external forces)" in text
    assert f"injected {summary.n}" in text


def test_resume_of_a_finished_run_says_there_is_nothing_to_do(tmp_path, capsys):
    from psph.cli import main
    from psph.run import run_scene
    run_scene(load_scene(DISC, "quick"), str(tmp_path / "d"), steps=3, progress=False)
    assert main(["resume", str(tmp_path / "d"), "--steps", "3", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "nothing to do" in out and "nan" not in out


def test_orbital_time_step_limit_is_a_fraction_of_the_dynamical_time():
    from psph.physics.gravity import orbital_timestep
    pos = np.array([[0.02, 0.0, 0.0], [0.3, 0.1, 0.0]])
    assert orbital_timestep(pos, (0, 0, 0), 0.5, 0.01) == pytest.approx(0.01 * np.sqrt(0.02**3 / 0.5))
    # and a disc scene's global step obeys it for a particle near the primary
    sc = load_scene(DISC, "quick", ["injection.enabled=false", "time.orbital=0.01"])
    from psph.particles import ParticleStore
    store = ParticleStore.from_arrays({
        "position": pos, "velocity": np.zeros((2, 3)), "mass": np.full(2, 1e-6),
        "internal_energy": np.full(2, 1e-4), "smoothing_length": np.full(2, 1e-3),
        "ids": np.arange(2), "fixed": np.zeros(2, bool)})
    sim = Simulation(sc, store=store, box=(-0.6 * np.ones(3), 0.6 * np.ones(3)))
    assert sim.dt <= 0.01 * np.sqrt(0.02**3 / 0.5) * (1 + 1e-12)
