"""Disc thermodynamics (psph.physics.thermal): the locally isothermal equation of state,
beta cooling, the radiated-energy channel, and injection by mass-transfer rate."""
import math

import numpy as np
import pytest

from psph.physics.thermal import TemperatureProfile, relax
from psph.scene import SceneError, load_scene, resolve
from psph.simulation import Simulation


def ring_scene(**sections):
    """A 2D Keplerian ring about a unit point mass (600 particles), AV off, a fixed step."""
    raw = {
        "scene": {"name": "t", "dimension": 2, "end_time": 1.0},
        "kernel": {"scheme": "sph", "h": 0.09},
        "eos": {"type": "ideal"},
        "physics": {"artificial_viscosity": "none", "isolated_particles": "ballistic"},
        "gravity": {"kind": "point_mass", "mass": 1.0},
        "time": {"dt_max": 2e-4},
        "setup": {"kind": "ring", "n": 600, "nu": 0.0045, "ring_mass": 1e-10, "seed": 3},
    }
    for sec, keys in sections.items():
        raw.setdefault(sec, {}).update(keys)
    return resolve(raw)


PROFILE = {"aspect_ratio": 0.05, "r0": 1.0, "q": 0.375}


def run(scene, steps):
    sim = Simulation(scene)
    for _ in range(steps):
        sim.step()
    return sim


def test_relax_is_the_exact_solution_of_its_linear_equation():
    rng = np.random.default_rng(0)
    u0, u_eq = rng.uniform(0.1, 2.0, 50), rng.uniform(0.0, 2.0, 50)
    heat, omega = rng.uniform(-3.0, 3.0, 50), rng.uniform(0.5, 5.0, 50)
    beta, tau = 0.7, 0.3
    got = relax(u0, heat, u_eq, omega, beta, tau)
    # du/dt = a u + s, a = -Omega/beta + min(H, 0)/u0, s = u_eq Omega/beta + max(H, 0):
    # classical RK4 with 4000 steps (error ~ (a tau / 4000)^4, below 1e-13 here)
    a = -omega / beta + np.minimum(heat, 0.0) / u0
    s = u_eq * omega / beta + np.maximum(heat, 0.0)
    u, n = u0.copy(), 4000
    dt = tau / n
    for _ in range(n):
        k1 = a * u + s
        k2 = a * (u + 0.5 * dt * k1) + s
        k3 = a * (u + 0.5 * dt * k2) + s
        k4 = a * (u + dt * k3) + s
        u = u + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.max(np.abs(got - u) / u) < 1e-12
    # positive for any step, between u0 and the equilibrium
    big = relax(u0, heat, u_eq, omega, beta, 1e6)
    assert np.all(big > 0.0) and np.all(got > 0.0)


def test_beta_to_zero_is_the_profile_to_the_bit():
    rng = np.random.default_rng(1)
    u0, u_eq = rng.uniform(0.1, 2.0, 40), rng.uniform(1e-3, 2.0, 40)
    heat, omega = rng.uniform(-3.0, 3.0, 40), rng.uniform(0.5, 5.0, 40)
    for tau in (1e-6, 1e-3, 0.1):
        assert np.array_equal(relax(u0, heat, u_eq, omega, 1e-30, tau), u_eq)
    assert np.array_equal(relax(u0, heat, u_eq, omega, 0.0, 0.1), u_eq)


def test_profile_powers_and_binary_form():
    prof = TemperatureProfile(0.5, 0.5, 0.1, 0.1, 0.375, 5.0 / 3.0)
    r = np.array([0.05, 0.1, 0.2, 0.4])
    pos = np.column_stack((r, np.zeros(4), np.full(4, 0.03)))   # z does not matter
    cs = np.sqrt(prof.sound_speed_sq(pos))
    # c_s = H/R v_K at r0, and c_s ~ R^-q
    assert cs[1] == pytest.approx(0.1 * math.sqrt(0.5 / 0.1), rel=1e-14)
    assert np.allclose(np.diff(np.log(cs)) / np.diff(np.log(r)), -0.375, atol=1e-12)
    assert np.allclose(prof.u_eq(pos), cs ** 2 / (2.0 / 3.0), rtol=1e-14)
    assert np.allclose(prof.omega(pos), np.sqrt(0.5 / r ** 3), rtol=1e-14)
    # the binary form: c_s^2 ~ (M1/R1 + M2/R2)^(2q), the primary's alone far from the secondary
    both = TemperatureProfile(0.5, 0.5, 0.1, 0.1, 0.5, 5.0 / 3.0, binary=True)
    p = np.array([[0.3, 0.0, 0.0]])
    phi = 0.5 / 0.3 + 0.5 / 0.7
    assert both.sound_speed_sq(p)[0] == pytest.approx(both.cs0_sq * phi / 5.0, rel=1e-14)


def test_beta_to_zero_equals_the_locally_isothermal_run():
    """Same pressures at every force evaluation, so the same orbits to the bit (AV off and
    a fixed step: the sound speeds, isothermal and adiabatic, enter neither)."""
    iso = run(ring_scene(eos={"type": "locally_isothermal", **PROFILE}), 30)
    cool = Simulation(ring_scene(cooling={"kind": "beta", "beta": 1e-30, **PROFILE}))
    # (the locally isothermal gas starts on its profile; the cooled one is put there)
    cool.store["internal_energy"] = cool.thermal.profile.u_eq(cool.store["position"])
    cool.compute_forces()
    for _ in range(30):
        cool.step()
    for f in ("position", "velocity", "internal_energy", "density", "pressure"):
        assert np.array_equal(iso.store[f], cool.store[f]), f
    assert iso.counters["radiated_energy"] == pytest.approx(
        cool.counters["radiated_energy"], rel=1e-12, abs=1e-30)


def test_ring_at_its_equilibrium_temperature_stays_there():
    """A pressure-free ring on circular orbits (nothing heats it): gas on the profile stays
    on it to round-off, and gas off it relaxes as exp(-Omega t / beta) (each particle's
    own Omega, its R fixed to the leapfrog's accuracy)."""
    scene = ring_scene(physics={"pressure": False},
                       cooling={"kind": "beta", "beta": 0.2, **PROFILE})
    sim = Simulation(scene)
    prof = sim.thermal.profile
    u_eq0 = prof.u_eq(sim.store["position"])
    half = sim.store.n // 2
    start = u_eq0.copy()
    start[half:] *= 3.0            # the second half starts three times too hot
    sim.store["internal_energy"] = start
    omega = prof.omega(sim.store["position"])
    sim.compute_forces()
    for _ in range(200):
        sim.step()
    u, u_eq = sim.store["internal_energy"], prof.u_eq(sim.store["position"])
    order = np.argsort(sim.store["ids"])          # the ring keeps its ids and order
    u, u_eq = u[order], u_eq[order]
    assert np.max(np.abs(u[:half] / u_eq[:half] - 1.0)) < 1e-6
    expect = np.exp(-omega[half:] * sim.time / 0.2)
    got = (u[half:] - u_eq[half:]) / (2.0 * u_eq0[half:])
    assert np.max(np.abs(got / expect - 1.0)) < 1e-3


def test_radiated_energy_is_the_thermal_energy_removed():
    """No pressure and no AV: nothing heats, so the gas's thermal energy falls by exactly
    the radiated energy (round-off), and the monitor's budget closes."""
    from psph.io.statistics import StatisticsMonitor

    scene = ring_scene(physics={"pressure": False},
                       cooling={"kind": "beta", "beta": 0.5, "target": "zero", **PROFILE})
    sim = Simulation(scene)
    sim.store["internal_energy"] = 0.01
    sim.compute_forces()
    mon = StatisticsMonitor(None, 1)
    first = mon.record(sim)
    for _ in range(100):
        sim.step()
    last = mon.record(sim)
    removed = first["thermal"] - last["thermal"]
    # beta = 0.5 at Omega = 1 over t = 0.02: 1 - exp(-0.04) = 3.9 % of it went
    assert removed == pytest.approx(first["thermal"] * (1.0 - math.exp(-0.04)), rel=0.05)
    assert sim.counters["radiated_energy"] == pytest.approx(removed, rel=1e-13)
    # the rest of the budget is the leapfrog's (kinetic + potential)
    assert abs(last["energy_error"]) < 1e-6


def test_locally_isothermal_gas_sits_on_its_profile_and_budget_closes():
    from psph.io.statistics import StatisticsMonitor

    scene = ring_scene(eos={"type": "locally_isothermal", **PROFILE},
                       physics={"artificial_viscosity": "monaghan"}, time={"dt_max": 1e-3})
    sim = Simulation(scene)
    mon = StatisticsMonitor(None, 1)
    mon.record(sim)
    for _ in range(50):
        sim.step()
    row = mon.record(sim)
    prof = sim.thermal.profile
    assert np.array_equal(sim.store["internal_energy"], prof.u_eq(sim.store["position"]))
    assert np.array_equal(sim.store["sound_speed"] ** 2 > 0, np.ones(sim.store.n, bool))
    assert np.allclose(sim.store["pressure"], (2.0 / 3.0) * sim.store["density"]
                       * sim.store["internal_energy"], rtol=1e-14)
    assert abs(row["energy_error"]) < 1e-6
    assert sim.counters["radiated_energy"] != 0.0


@pytest.mark.parametrize("change, message", [
    ({"gravity": {"kind": "none"}, "eos": {"type": "locally_isothermal"}},
     "needs a central mass"),
    ({"cooling": {"kind": "beta"}, "eos": {"type": "isothermal"}},
     "cooling acts on an ideal gas"),
    ({"cooling": {"kind": "beta", "beta": -1.0}}, "must be > 0"),
    ({"eos": {"type": "locally_isothermal", "centre": "binary"}}, "needs [gravity] kind = 'binary'"),
    ({"eos": {"type": "locally_isothermal", "aspect_ratio": 0.0}}, "must be in (0.0, 1.0]"),
    ({"cooling": {"kind": "beta", "tempo": 1}}, "unknown key 'tempo'"),
])
def test_bad_thermodynamics_is_refused_with_the_key(change, message):
    with pytest.raises(SceneError, match=message.replace("[", r"\[").replace("(", r"\(")
                       .replace(")", r"\)").replace("]", r"\]")):
        ring_scene(**change)


def test_rate_injection_delivers_the_set_mass_rate():
    """The injected mass is Mdot t to half a particle at every step (no step-size noise)."""
    scene = load_scene("jobs/disc_cooled.toml", preset="quick",
                       overrides=["boundaries.accretion_radius=0.3"])
    sim = Simulation(scene)
    inj = sim.term("injection")
    worst = 0.0
    for _ in range(300):
        sim.step()
        injected = sim.counters.get("injected_mass", 0.0)
        worst = max(worst, abs(injected - inj.rate * sim.time) / inj.mass)
    # (a sanity count, not a tolerance: dt_max = 3e-4 holds 300 steps to t ~ 0.09, 14 particles)
    assert sim.counters["injected_count"] >= 12
    assert worst <= 0.5 + 1e-9
    # the same on the rate's own clock: 8e16 g/s in g/s
    from psph.units import BinaryUnits

    units = BinaryUnits.from_scene(scene)
    assert inj.rate * units.mass_rate == pytest.approx(8e16, rel=1e-12)


def test_rate_injection_positions_are_a_gaussian_stream_without_close_pairs():
    from scipy.spatial.distance import pdist

    from psph.boundaries.injection import RateInjection

    scene = load_scene("jobs/disc_cooled.toml")
    inj = RateInjection.from_scene(scene)
    n = 200 * inj.n_layer
    pts = inj.positions(0, n, 0.0)          # every particle at its start (t < t_k)
    across = pts[:, 1:] - np.array([0.0, 0.0])
    # the cross-section's second moment per axis is the Gaussian's sigma^2 (quantile
    # sampling of a truncated Gaussian: within 10 %)
    assert np.sqrt(np.mean(across ** 2, axis=0)) == pytest.approx(
        [inj.width, inj.width], rel=0.1)
    # the positions of particle k depend on k alone
    assert np.array_equal(inj.positions(50, 60, 0.0), pts[50:60])
    # no pair of a layer closer than a third of h
    layer = inj.positions(0, inj.n_layer, 0.0)
    assert pdist(layer).min() > scene.kernel.h / 3


def test_thermal_term_and_its_field_exist_only_when_the_scene_names_it():
    """The ideal-gas ring has no thermal term and no heating field; the locally
    isothermal ring has both, and its kicks are counted (two per step)."""
    plain = Simulation(ring_scene())
    assert plain.thermal is None and not plain.store.has("heating")
    iso = Simulation(ring_scene(eos={"type": "locally_isothermal", **PROFILE}))
    assert iso.store.has("heating")
    for _ in range(3):
        iso.step()
    assert iso.thermal.calls["kick"] == 6
