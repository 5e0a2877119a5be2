"""The spreading ring's exact solution (eq. B1), the Sigma(r) measurement and the L1 figure."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import gamma

from psph.analysis.ring import (
    measure_sigma,
    ring_disc_mass,
    ring_fit_tau,
    ring_l1_error,
    ring_peak,
    ring_radial_velocity,
    ring_sigma,
    ring_sigma_binned,
    ring_window,
    tau_of_time,
    time_of_tau,
)
from psph.io.snapshot import Snapshot
from psph.scene import resolve

PAPER_RING_MASS = 40000 * 2.5e-15


def plane_integral(tau, r0=1.0, mass=1.0):
    """int_0^inf 2 pi r Sigma dr by adaptive quadrature, split at the ring."""
    f = lambda r: 2 * math.pi * r * ring_sigma(r, tau, r0, mass)  # noqa: E731
    opts = dict(limit=400, epsabs=1e-15 * mass, epsrel=1e-13)
    return quad(f, 0, r0, **opts)[0] + quad(f, r0, np.inf, **opts)[0]


@pytest.mark.parametrize("tau", (0.01, 0.05, 0.2))
@pytest.mark.parametrize("r0, mass", ((1.0, 1.0), (2.0, PAPER_RING_MASS)))
def test_plane_integral_is_the_ring_mass_less_what_the_centre_accreted(tau, r0, mass):
    # given eq. B1 / when integrated over the plane / then the disc holds M P(1/4, 1/tau),
    # and disc + accreted = M: mass is conserved to 1e-6 of M
    m_disc = plane_integral(tau, r0, mass)
    assert abs(m_disc - ring_disc_mass(tau, mass)) <= 1e-6 * mass
    accreted = mass - ring_disc_mass(tau, mass)
    assert abs(m_disc + accreted - mass) <= 1e-6 * mass
    if tau <= 0.05:  # at most 6e-11 of M has reached the centre by tau = 0.05
        assert abs(m_disc - mass) <= 1e-6 * mass
    else:            # by tau = 0.2, 4.9e-4 of M has
        assert abs((mass - m_disc) / mass - 4.92e-4) < 1e-6


def test_disc_mass_falls_at_the_rate_mass_flows_into_the_centre():
    # mass flux at r = 0 with constant nu: 3 pi nu Sigma(0); dt = r0^2 dtau / (12 nu)
    # so dM_disc/dtau = -(pi r0^2 / 4) Sigma(0, tau)
    tau, d, r0 = 0.2, 1e-4, 1.3
    slope = (plane_integral(tau + d, r0) - plane_integral(tau - d, r0)) / (2 * d)
    inflow = math.pi * r0**2 / 4 * ring_sigma(0.0, tau, r0)
    assert abs(slope + inflow) < 1e-5 * inflow


def test_centre_value_is_the_limit_of_the_profile():
    tau = 0.5
    limit = 1 / (math.pi * tau) * tau**-0.25 / gamma(1.25) * math.exp(-1 / tau)
    assert ring_sigma(0.0, tau) == pytest.approx(limit, rel=1e-14)
    assert ring_sigma(1e-9, tau) == pytest.approx(limit, rel=1e-8)


def test_small_tau_is_a_narrow_gaussian_ring_at_r0():
    # I_1/4(z) ~ e^z / sqrt(2 pi z) (1 + 3/(32 z)): relative error 3 tau / 64 = 4.7e-5
    tau, r0, mass = 1e-3, 1.0, 1.0
    s = r0 * math.sqrt(tau / 2)
    r = np.linspace(r0 - 4 * s, r0 + 4 * s, 401)
    gauss = (mass / (2 * math.pi * r0 * math.sqrt(2 * math.pi) * s)
             * (r / r0) ** -0.75 * np.exp(-((r - r0) ** 2) / (2 * s * s)))
    assert np.max(np.abs(ring_sigma(r, tau, r0, mass) / gauss - 1)) < 1e-4
    r_peak, _ = ring_peak(tau, r0, mass)
    assert abs(r_peak - r0 * (1 - 3 * tau / 8)) < 1e-6
    # the mass-weighted radial spread is the Gaussian's s (1 %)
    w = 2 * math.pi * r * ring_sigma(r, tau, r0, mass)
    mean = np.sum(w * r) / np.sum(w)
    assert abs(math.sqrt(np.sum(w * (r - mean) ** 2) / np.sum(w)) / s - 1) < 0.01


def test_radial_velocity_carries_the_mass_the_profile_gains_and_loses():
    # continuity: dSigma/dt = -(1/r) d(r Sigma v_r)/dr, with dtau/dt = 12 nu / r0^2
    nu, tau, r0 = 0.0045, 0.05, 1.2
    r = r0 * np.linspace(0.4, 1.6, 13)
    d, dt = 1e-5 * r0, 1e-6
    flux = lambda q: q * ring_sigma(q, tau, r0) * ring_radial_velocity(q, tau, nu, r0)  # noqa: E731
    outflow = (flux(r + d) - flux(r - d)) / (2 * d) / r
    dtau = 12 * nu * dt / r0**2
    gain = (ring_sigma(r, tau + dtau, r0) - ring_sigma(r, tau - dtau, r0)) / (2 * dt)
    assert np.max(np.abs(gain + outflow)) < 1e-6 * np.max(np.abs(gain))
    # and the closed form is the defining v_r = -3 / (Sigma r^1/2) d(nu Sigma r^1/2)/dr
    g = lambda q: nu * ring_sigma(q, tau, r0) * np.sqrt(q)  # noqa: E731
    direct = -3 / (ring_sigma(r, tau, r0) * np.sqrt(r)) * (g(r + d) - g(r - d)) / (2 * d)
    np.testing.assert_allclose(ring_radial_velocity(r, tau, nu, r0), direct, rtol=1e-7)


def test_window_edges_sit_at_the_stated_fraction_of_the_peak():
    tau = 0.05
    _, peak = ring_peak(tau)
    lo, hi = ring_window(tau, fraction=0.01)
    assert ring_sigma(lo, tau) == pytest.approx(0.01 * peak, rel=1e-9)
    assert ring_sigma(hi, tau) == pytest.approx(0.01 * peak, rel=1e-9)
    assert 0.45 < lo < 0.55 and 1.4 < hi < 1.5


def test_tau_and_time_convert_both_ways():
    # the paper's ring: nu = c_s h = 0.05 * 0.09, starts at tau = 0.018
    t = time_of_tau(0.05, 0.0045, 1.0, tau0=0.018)
    assert t == pytest.approx(0.032 / 0.054, rel=1e-14)
    assert tau_of_time(t, 0.0045, 1.0, tau0=0.018) == pytest.approx(0.05, rel=1e-14)
    assert tau_of_time(1.0, 0.01, 2.0) == pytest.approx(0.03, rel=1e-14)


def test_measure_sigma_divides_annulus_mass_by_annulus_area():
    # given k particles of mass 0.5 in annulus k (plus two outside every bin)
    edges = np.array([0.0, 0.5, 1.0, 2.0])
    radii = np.array([0.2, 0.7, 0.9, 1.1, 1.5, 1.9, 2.5, 3.0])
    phi = np.linspace(0, 5, radii.size)
    centre = np.array([0.3, -0.2])
    pos = np.c_[centre[0] + radii * np.cos(phi), centre[1] + radii * np.sin(phi),
                np.full(radii.size, 7.0)]  # a z coordinate is ignored
    sigma = measure_sigma(pos, np.full(radii.size, 0.5), edges, centre=centre)
    area = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    np.testing.assert_allclose(sigma, 0.5 * np.array([1, 2, 3]) / area, rtol=1e-14)


def rejection_sample(n, tau, seed):
    """Radii drawn from 2 pi r Sigma(r, tau) on its 1e-4 window (independent of the setup's sampler)."""
    rng = np.random.default_rng(seed)
    lo, hi = ring_window(tau, fraction=1e-4)
    top = 1.01 * max(r * ring_sigma(r, tau) for r in np.linspace(lo, hi, 2001))
    out = []
    while sum(map(len, out)) < n:
        r = rng.uniform(lo, hi, 4 * n)
        out.append(r[rng.uniform(0, top, r.size) < r * ring_sigma(r, tau)])
    r = np.concatenate(out)[:n]
    phi = rng.uniform(0, 2 * math.pi, n)
    return np.c_[r * np.cos(phi), r * np.sin(phi)]


def expected_noise_l1(n, tau, bins=50):
    """E[L1] of n particles exactly sampled: sqrt(2/pi) binomial sigma per bin, over the peak."""
    edges = np.linspace(*ring_window(tau), bins + 1)
    exact = ring_sigma_binned(edges, tau)
    area = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    p = exact * area
    return float(np.mean(math.sqrt(2 / math.pi) * np.sqrt(n * p * (1 - p)) / n / area)
                 / exact.max())


@pytest.mark.parametrize("n, noise", ((4000, 0.0322), (40000, 0.0102)))
def test_particles_sampled_from_a_profile_give_it_back_to_within_counting_noise(n, noise):
    # given n particles drawn from Sigma(r, 0.018) / when binned / then L1 <= 1.6 x the
    # expected counting noise, which falls as 1/sqrt(n) (0.032 at 4000, 0.010 at 40 000)
    tau = 0.018
    assert expected_noise_l1(n, tau) == pytest.approx(noise, rel=0.01)
    pos = rejection_sample(n, tau, seed=7)
    assert ring_l1_error((pos, np.full(n, 1.0 / n)), tau) <= 1.6 * noise


def bin_mass_particles(tau_profile, tau_window, mass=PAPER_RING_MASS, bins=50):
    """One particle per bin at its centre carrying the exact bin mass of Sigma(r, tau_profile)."""
    edges = np.linspace(*ring_window(tau_window), bins + 1)
    area = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    m = ring_sigma_binned(edges, tau_profile, 1.0, mass) * area
    return np.c_[0.5 * (edges[1:] + edges[:-1]), np.zeros(bins)], m


def test_l1_is_zero_for_the_exact_profile_and_0_2_for_the_unspread_ring():
    pos, m = bin_mass_particles(0.05, 0.05)
    assert ring_l1_error((pos, m), 0.05, mass=PAPER_RING_MASS) < 1e-12
    # the acceptance figure (<= 0.1 at tau = 0.05) rejects a ring that has not spread
    pos, m = bin_mass_particles(0.018, 0.05)
    assert ring_l1_error((pos, m), 0.05, mass=PAPER_RING_MASS) == pytest.approx(0.2001, abs=5e-4)


@pytest.mark.parametrize("tau_true", (0.03, 0.08))
def test_fit_recovers_the_tau_of_a_profile(tau_true):
    pos, m = bin_mass_particles(tau_true, 0.05)
    assert ring_fit_tau((pos, m), 0.05, mass=PAPER_RING_MASS) == pytest.approx(tau_true, rel=1e-4)


def ring_scene(n=4000):
    return resolve({
        "scene": {"name": "ring", "dimension": 2, "end_time": 1.0},
        "kernel": {"h": 0.09},
        "eos": {"type": "isothermal", "sound_speed": 0.05},
        "physics": {"pressure": False},
        "setup": {"kind": "ring", "n": n},
    })


def test_a_ring_snapshot_supplies_tau_r0_and_mass_from_its_scene():
    # given a snapshot at the time the ring reaches tau = 0.05, holding the unspread particles
    from psph.setups import build_initial_conditions

    scene = ring_scene()
    a = build_initial_conditions(scene).arrays
    snap = Snapshot(path="<memory>", time=float(time_of_tau(0.05, 0.0045, 1.0, 0.018)), step=0,
                    dimension=2, box_size=np.array([4.0, 4.0]),
                    fields={"position": a["position"][:, :2], "mass": a["mass"], "ids": a["ids"]},
                    scene_text=scene.to_toml())
    l1 = ring_l1_error(snap)
    assert l1 == ring_l1_error((a["position"], a["mass"]), 0.05, mass=1e-10)
    assert 0.18 < l1 < 0.22


def test_ring_l1_error_refuses_arrays_without_tau_and_other_setups():
    with pytest.raises(ValueError, match="tau is required"):
        ring_l1_error((np.zeros((3, 2)), np.ones(3)))
    snap = Snapshot(path="<memory>", time=0.0, step=0, dimension=1, box_size=np.ones(1),
                    fields={}, scene_text='[setup]\nkind = "shock_tube"\n')
    with pytest.raises(ValueError, match="setup.kind = 'ring'"):
        ring_l1_error(snap)
