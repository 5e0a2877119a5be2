"""Exact Riemann solver: Toro's tests, jump conditions, conservation, vacuum."""
import math

import numpy as np
import pytest

from psph.analysis.riemann import RiemannSolution

# Toro (2009), Tables 4.1 and 4.3, gamma = 1.4: (left, right, p*, u*, rho*L, rho*R),
# the star values as printed (strings: their digits set the tolerance).
# Test 5's u* is +8.68975 (the left gas moves right into the right one).
TORO = {
    "1 Sod": ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), "0.30313", "0.92745", "0.42632", "0.26557"),
    "2 123": ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), "0.00189", "0.00000", "0.02185", "0.02185"),
    "3": ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), "460.894", "19.5975", "0.57506", "5.99924"),
    "4": ((1.0, 0.0, 0.01), (1.0, 0.0, 100.0), "46.0950", "-6.19633", "5.99242", "0.57511"),
    "5": ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950),
          "1691.64", "8.68975", "14.2823", "31.0426"),
}


def _tolerance(printed: str) -> float:
    """Absolute tolerance for a printed value: 1e-5 relative, but never below
    half a unit of its last printed digit (0.00189 has only 3 significant
    digits, so 1e-5 relative would test the rounding, not the solver)."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return max(1e-5 * abs(float(printed)), 0.5 * 10.0 ** -decimals)


@pytest.mark.parametrize("name", list(TORO))
def test_toro_star_states(name):
    # given Toro's test problem, when solved, then p*, u*, rho*L, rho*R match his table
    left, right, *star = TORO[name]
    sol = RiemannSolution(*left, *right, gamma=1.4)
    for attr, printed in zip(("p_star", "u_star", "rho_star_l", "rho_star_r"), star):
        got = getattr(sol, attr)
        assert abs(got - float(printed)) <= _tolerance(printed), (name, attr, got, printed)


@pytest.mark.parametrize("name", list(TORO))
def test_star_pressure_is_the_root(name):
    # given the solution, then f(p*) vanishes to round-off and u* agrees from both sides
    left, right, *_ = TORO[name]
    sol = RiemannSolution(*left, *right, gamma=1.4)
    f, _ = sol._f(sol.p_star)
    assert abs(f) < 1e-12 * max(1.0, abs(sol.u_r - sol.u_l), sol.c_l, sol.c_r)
    fl, _ = sol._pressure_function(sol.p_star, sol.rho_l, sol.p_l, sol.c_l)
    fr, _ = sol._pressure_function(sol.p_star, sol.rho_r, sol.p_r, sol.c_r)
    assert sol.u_l - fl == pytest.approx(sol.u_r + fr, rel=1e-12, abs=1e-12)
    assert sol.iterations < 20


def test_123_problem_is_symmetric():
    sol = RiemannSolution(1.0, -2.0, 0.4, 1.0, 2.0, 0.4, gamma=1.4)
    assert abs(sol.u_star) < 1e-12
    assert sol.left_wave == sol.right_wave == "rarefaction"


def _rankine_hugoniot_residuals(rho_a, u_a, p_a, rho_b, u_b, p_b, s, gamma):
    """Relative jumps of mass, momentum and energy flux across a wave of speed s."""
    wa, wb = u_a - s, u_b - s
    mass = (rho_a * wa, rho_b * wb)
    momentum = (rho_a * wa**2 + p_a, rho_b * wb**2 + p_b)
    enthalpy = (gamma * p_a / ((gamma - 1) * rho_a) + 0.5 * wa**2,
                gamma * p_b / ((gamma - 1) * rho_b) + 0.5 * wb**2)
    return [abs(x - y) / max(abs(x), abs(y)) for x, y in (mass, momentum, enthalpy)]


@pytest.mark.parametrize("name", ["1 Sod", "3", "4", "5"])
@pytest.mark.parametrize("gamma", [1.4, 5.0 / 3.0])
def test_rankine_hugoniot_across_shocks(name, gamma):
    # given a problem with shocks, then mass, momentum and energy fluxes are
    # continuous across each shock (in its frame) to 1e-10
    left, right, *_ = TORO[name]
    sol = RiemannSolution(*left, *right, gamma=gamma)
    speeds = sol.wave_speeds()
    checked = 0
    if sol.right_wave == "shock":
        res = _rankine_hugoniot_residuals(sol.rho_r, sol.u_r, sol.p_r, sol.rho_star_r,
                                          sol.u_star, sol.p_star, speeds["right_shock"], gamma)
        assert max(res) < 1e-10, res
        checked += 1
    if sol.left_wave == "shock":
        res = _rankine_hugoniot_residuals(sol.rho_l, sol.u_l, sol.p_l, sol.rho_star_l,
                                          sol.u_star, sol.p_star, speeds["left_shock"], gamma)
        assert max(res) < 1e-10, res
        checked += 1
    assert checked >= 1


def test_sampled_shock_jump_matches_star_state():
    # given Sod, when sampled either side of the shock, then the states are R and *R
    sol = RiemannSolution(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=1.4, x0=0.5)
    xs = sol.shock_position(0.2)
    assert xs == pytest.approx(0.5 + 0.2 * sol.wave_speeds()["right_shock"])
    rho, u, p, e = sol.sample([xs - 1e-9, xs + 1e-9], 0.2)
    np.testing.assert_allclose(rho, [sol.rho_star_r, 0.125], rtol=1e-14)
    np.testing.assert_allclose(u, [sol.u_star, 0.0], atol=1e-14)
    np.testing.assert_allclose(p, [sol.p_star, 0.1], rtol=1e-14)
    np.testing.assert_allclose(e, p / (0.4 * rho), rtol=1e-14)


def test_gamma_five_thirds_symmetric_rarefactions_closed_form():
    # given two gases moving apart at +-v, gamma = 5/3: two rarefactions, u* = 0 and
    # p* = p (1 - (gamma-1) v / (2 c))^(2 gamma/(gamma-1)) exactly
    g, rho, p, v = 5.0 / 3.0, 1.0, 1.0, 0.5
    c = math.sqrt(g * p / rho)
    sol = RiemannSolution(rho, -v, p, rho, v, p, gamma=g)
    assert sol.p_star == pytest.approx(p * (1 - (g - 1) * v / (2 * c)) ** (2 * g / (g - 1)), rel=1e-13)
    assert abs(sol.u_star) < 1e-13
    assert sol.rho_star_l == pytest.approx(rho * (sol.p_star / p) ** (1 / g), rel=1e-13)


def test_gamma_five_thirds_strong_shock_compression():
    # given a blast wave p_L/p_R = 1e4 (paper B2), gamma = 5/3, then the shock
    # compresses close to the strong-shock limit (gamma+1)/(gamma-1) = 4, below it
    sol = RiemannSolution(1.0, 0.0, 1e4, 1.0, 0.0, 1.0, gamma=5.0 / 3.0)
    assert sol.right_wave == "shock" and sol.left_wave == "rarefaction"
    assert 3.8 < sol.rho_star_r < 4.0


@pytest.mark.parametrize("gamma", [1.4, 5.0 / 3.0])
def test_sampled_solution_conserves_mass_momentum_energy(gamma):
    # given the Sod states, when the exact solution is integrated over a box the
    # waves have not left, then mass, momentum and energy equal their initial
    # values minus the boundary fluxes (zero mass flux, pressure flux for momentum)
    sol = RiemannSolution(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=gamma)
    t, a, b = 0.2, -1.0, 1.0
    x = np.linspace(a, b, 400_001)
    rho, u, p, e = sol.sample(x, t)
    mass = _trapezoid(rho, x)
    momentum = _trapezoid(rho * u, x)
    energy = _trapezoid(rho * (e + 0.5 * u**2), x)
    assert mass == pytest.approx(1.0 * 1.0 + 0.125 * 1.0, rel=1e-5)
    assert momentum == pytest.approx(t * (1.0 - 0.1), rel=1e-5)
    e0 = (1.0 + 0.1) / (gamma - 1)  # rho e = p / (gamma - 1), both halves length 1
    assert energy == pytest.approx(e0, rel=1e-5)


def _trapezoid(y, x):
    # np.trapezoid is numpy >= 2 only (pyproject allows 1.24)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def test_wave_positions_names_and_order():
    sod = RiemannSolution(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=1.4, x0=0.5)
    pos = sod.wave_positions(0.2)
    assert list(pos) == ["left_head", "left_tail", "contact", "right_shock"]
    assert list(pos.values()) == sorted(pos.values())
    two_shocks = RiemannSolution(*TORO["5"][0], *TORO["5"][1], gamma=1.4)
    assert list(two_shocks.wave_positions(1.0)) == ["left_shock", "contact", "right_shock"]
    test4 = RiemannSolution(*TORO["4"][0], *TORO["4"][1], gamma=1.4)
    assert list(test4.wave_positions(1.0)) == ["left_shock", "contact", "right_tail", "right_head"]
    with pytest.raises(ValueError, match="no right shock"):
        test4.shock_position(1.0)


def test_sample_at_time_zero_is_the_initial_state():
    sol = RiemannSolution(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=1.4, x0=0.5)
    rho, u, p, _ = sol.sample([0.2, 0.8], 0.0)
    np.testing.assert_array_equal(rho, [1.0, 0.125])
    np.testing.assert_array_equal(p, [1.0, 0.1])


def test_rarefaction_fan_is_continuous():
    # given the Sod fan, then the sampled solution is continuous at its head and tail
    sol = RiemannSolution(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, gamma=1.4)
    pos = sol.wave_positions(1.0)
    for key in ("left_head", "left_tail"):
        r, v, q, _ = sol.sample([pos[key] - 1e-10, pos[key] + 1e-10], 1.0)
        np.testing.assert_allclose(r[0], r[1], rtol=1e-8)
        np.testing.assert_allclose(v[0], v[1], atol=1e-8)
        np.testing.assert_allclose(q[0], q[1], rtol=1e-8)


def test_vacuum_generation_is_an_error():
    # given gases receding faster than 2 (cL + cR)/(gamma - 1), then ValueError naming it
    with pytest.raises(ValueError, match=r"vacuum.*2 \(c_L \+ c_R\) / \(gamma - 1\) > u_R - u_L"):
        RiemannSolution(1.0, -10.0, 0.4, 1.0, 10.0, 0.4, gamma=1.4)


@pytest.mark.parametrize("bad", [dict(gamma=1.0), dict(p_l=0.0), dict(rho_r=-1.0)])
def test_invalid_states_are_errors(bad):
    args = dict(rho_l=1.0, u_l=0.0, p_l=1.0, rho_r=0.125, u_r=0.0, p_r=0.1, gamma=1.4)
    args.update(bad)
    with pytest.raises(ValueError, match=next(iter(bad))):
        RiemannSolution(**args)


#: the paper's tubes (jobs/sod_a.toml, sod_b.toml, blast.toml: gamma = 5/3, rho_L = 1,
#: c_L = 1, at rest), as (rho_L, p_L, rho_R, p_R) with p = (gamma - 1) rho u
PAPER_TUBES = {
    "sod_a": (1.0, 0.6, 1.0 / 3.0, 0.1),
    "sod_b": (1.0, 0.6, 1.0 / 3.0, 0.2),
    "blast": (1.0, 0.6, 1.0, 0.00006),
}


@pytest.mark.parametrize("name", list(PAPER_TUBES))
def test_paper_tube_star_state_satisfies_the_wave_relations(name):
    # Toro publishes no star values for the paper's gamma = 5/3 tubes, so the
    # solver's star state is checked against the five relations that fix it,
    # written here from the conservation laws and not from the solver's
    # pressure functions: the three Rankine-Hugoniot conditions across the right
    # shock (in the shock frame) and, across the left rarefaction, the isentrope
    # p / rho^gamma and the Riemann invariant u + 2 c / (gamma - 1).
    g = 5.0 / 3.0
    rho_l, p_l, rho_r, p_r = PAPER_TUBES[name]
    sol = RiemannSolution(rho_l, 0.0, p_l, rho_r, 0.0, p_r, gamma=g)
    assert (sol.left_wave, sol.right_wave) == ("rarefaction", "shock")
    s = sol.wave_speeds()["right_shock"]
    # then each relation holds to 1e-12 relative (round-off of the Newton root)
    res = _rankine_hugoniot_residuals(rho_r, 0.0, p_r, sol.rho_star_r, sol.u_star,
                                      sol.p_star, s, g)
    assert max(res) < 1e-12, res
    assert sol.p_star / sol.rho_star_l**g == pytest.approx(p_l / rho_l**g, rel=1e-12)
    c_l, c_star = math.sqrt(g * p_l / rho_l), math.sqrt(g * sol.p_star / sol.rho_star_l)
    assert sol.u_star + 2 * c_star / (g - 1) == pytest.approx(2 * c_l / (g - 1), rel=1e-12)
    # and the star state lies strictly between the initial ones (a real wave pair)
    assert p_r < sol.p_star < p_l and sol.u_star > 0.0


@pytest.mark.parametrize("name", list(PAPER_TUBES))
def test_sampled_rarefaction_fan_is_the_self_similar_one(name):
    # inside the left fan the left-running characteristic through the origin is
    # x / t = u - c, and u + 2 c / (gamma - 1) and p / rho^gamma keep their
    # left-state values (Toro 2009, section 4.4): checked at 50 points, 1e-12
    g = 5.0 / 3.0
    rho_l, p_l, rho_r, p_r = PAPER_TUBES[name]
    sol = RiemannSolution(rho_l, 0.0, p_l, rho_r, 0.0, p_r, gamma=g, x0=0.3)
    t = 0.7
    pos = sol.wave_positions(t)
    x = np.linspace(pos["left_head"], pos["left_tail"], 52)[1:-1]
    rho, u, p, _ = sol.sample(x, t)
    c = np.sqrt(g * p / rho)
    c_l = math.sqrt(g * p_l / rho_l)
    np.testing.assert_allclose(u - c, (x - 0.3) / t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(u + 2 * c / (g - 1), 2 * c_l / (g - 1), rtol=1e-12)
    np.testing.assert_allclose(p / rho**g, p_l / rho_l**g, rtol=1e-12)
