"""Two particles, by hand: Pi_ij, the acceleration, du/dt and the signal speed.

The expected numbers are worked out here from the formulas of docs/method.md
(the 1D cubic spline written out, Monaghan's Pi_ij, the pressure-multiplied
eta_ij of eq. A13), not by calling psph's kernel or viscosity functions, so
a wrong sign, a missing factor or a swapped index in the force loop fails.

Pair: h = 1, particle 0 at x = 0 moving at +1, particle 1 at x = 0.5 moving
at -1 (approaching), unit masses; densities, pressures and sound speeds are
given.  1D cubic spline, W(q) = 2/(3h) (1 - 3/2 q^2 + 3/4 q^3) for q < 1:
dW/dr at q = 1/2 is 2/(3h^2) (-3q + 9/4 q^2) = 2/3 (-3/2 + 9/16) = -5/8.
"""
import numpy as np
import pytest

from psph.kernels import get_kernel
from psph.neighbours import build_cell_grid
from psph.physics.hydro import AV_FORMS, hydro_forces

H, R = 1.0, 0.5
DW_DR = -5.0 / 8.0                   # dW/dr of the 1D cubic spline at q = 1/2, h = 1
GRAD_0 = DW_DR * (0.0 - R) / R       # grad_0 W_01 along x: x_01 / r dW/dr = +5/8
ALPHA, BETA, XI = 1.0, 2.0, 0.1


def pair_forces(av, rho, p, c):
    kern = get_kernel("cubic", 1)
    pos = np.array([[0.0, 0.0, 0.0], [R, 0.0, 0.0]])
    vel = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    ids = np.array([0, 1])
    grid = build_cell_grid(pos, ids, kern.radius(H), 1)
    o = grid.order
    acc, du, vsig = hydro_forces(
        np.arange(2), pos[o].copy(), vel[o].copy(), np.ones(2), np.full(2, H),
        np.asarray(rho, float)[o].copy(), np.asarray(p, float)[o].copy(),
        np.asarray(c, float)[o].copy(), grid.cell_coord, grid.cell_start, grid.dims,
        grid.offsets, kern.code, kern.dim, kern.norm, kern.support, AV_FORMS[av], ALPHA, BETA, XI)
    back = np.argsort(o)  # rows of particle 0 and 1
    return acc[back, 0], du[back], vsig[back]


def test_the_kernel_gradient_worked_out_here_is_the_cubic_spline():
    # a guard on the hand computation: -5/8 is the slope of the spline at q = 1/2
    w = lambda q: 2.0 / 3.0 * (1 - 1.5 * q * q + 0.75 * q ** 3)  # noqa: E731
    assert (w(0.5 + 1e-6) - w(0.5 - 1e-6)) / 2e-6 == pytest.approx(DW_DR, rel=1e-9)


def test_monaghan_viscosity_decelerates_and_heats_an_approaching_pair_without_pressure():
    # given p = 0 (only artificial viscosity acts), rho = 1, c = 1
    acc, du, vsig = pair_forces("monaghan", [1.0, 1.0], [0.0, 0.0], [1.0, 1.0])
    # mu = h v_01.x_01 / (r^2 + xi^2 h^2) = (2)(-0.5) / (0.25 + 0.01)
    mu = -1.0 / 0.26
    pi = (-ALPHA * 1.0 * mu + BETA * mu * mu) / 1.0   # = 33.43195...
    assert pi == pytest.approx(33.431952662721891, rel=1e-15)
    # then a_0 = -m (Pi) grad_0 W, a_1 = -a_0, du_0 = du_1 = m Pi/2 v_01.grad_0 W
    assert acc[0] == pytest.approx(-pi * GRAD_0, rel=1e-13)
    assert acc[1] == pytest.approx(+pi * GRAD_0, rel=1e-13)
    assert du[0] == pytest.approx(0.5 * pi * 2.0 * GRAD_0, rel=1e-13)
    assert du[1] == pytest.approx(du[0], rel=1e-13)
    # AV heats: both particles gain internal energy, and decelerate
    assert du[0] > 0 and du[1] > 0
    assert acc[0] < 0 < acc[1]
    # (with the values above, sum m (v.a + du) = 0: the heat is the kinetic energy lost;
    # tests/test_sod.py asserts the conservation of total energy in runs)
    # signal speed c_i + 1.2 (alpha c_i + beta |mu|): well above c (not so by construction)
    assert vsig == pytest.approx(1.0 + 1.2 * (ALPHA * 1.0 + BETA / 0.26), rel=1e-14)


def test_pressure_and_viscosity_of_an_unequal_pair():
    rho, p, c = [1.0, 0.5], [2.0, 0.25], [1.5, 0.9]
    acc, du, vsig = pair_forces("monaghan", rho, p, c)
    mu = -1.0 / 0.26
    pi = (-ALPHA * 0.5 * (1.5 + 0.9) * mu + BETA * mu * mu) / (0.5 * (1.0 + 0.5))
    p0, p1 = 2.0 / 1.0 ** 2, 0.25 / 0.5 ** 2          # p / rho^2 = 2, 1
    # grad_1 W_10 = -grad_0 W_01; v_10 . grad_1 W_10 = v_01 . grad_0 W_01
    assert acc[0] == pytest.approx(-(p0 + p1 + pi) * GRAD_0, rel=1e-13)
    assert acc[1] == pytest.approx(+(p0 + p1 + pi) * GRAD_0, rel=1e-13)
    assert du[0] == pytest.approx((p0 + 0.5 * pi) * 2.0 * GRAD_0, rel=1e-13)
    assert du[1] == pytest.approx((p1 + 0.5 * pi) * 2.0 * GRAD_0, rel=1e-13)
    assert vsig[0] == pytest.approx(1.5 + 1.2 * (ALPHA * 1.5 + BETA / 0.26), rel=1e-14)
    assert vsig[1] == pytest.approx(0.9 + 1.2 * (ALPHA * 0.9 + BETA / 0.26), rel=1e-14)


def test_pressure_multiplied_viscosity_scales_the_pressure_term():
    rho, p, c = [1.0, 0.5], [2.0, 0.25], [1.5, 0.9]
    acc, du, vsig = pair_forces("pressure_multiplied", rho, p, c)
    # eq. A12/A13: mu' = 2 h v.x / ((c_i + c_j)(r^2 + xi^2 h^2)), eta = -alpha mu' + beta mu'^2
    mu = 2.0 * (-1.0) / ((1.5 + 0.9) * 0.26)
    eta = -ALPHA * mu + BETA * mu * mu
    p0, p1 = 2.0, 1.0
    assert acc[0] == pytest.approx(-(p0 + p1) * (1 + eta) * GRAD_0, rel=1e-13)
    assert du[0] == pytest.approx(p0 * (1 + eta) * 2.0 * GRAD_0, rel=1e-13)
    assert du[1] == pytest.approx(p1 * (1 + eta) * 2.0 * GRAD_0, rel=1e-13)
    # its signal speed uses |mu'| (c_i + c_j) / 2, the velocity scale of mu
    assert vsig[0] == pytest.approx(1.5 + 1.2 * (ALPHA * 1.5 + BETA * abs(mu) * 1.2), rel=1e-14)
    # and with p = 0 there is no viscosity at all: the form multiplies the pressure
    acc0, du0, _ = pair_forces("pressure_multiplied", [1.0, 1.0], [0.0, 0.0], [1.0, 1.0])
    assert np.all(acc0 == 0.0) and np.all(du0 == 0.0)


def test_a_receding_pair_feels_pressure_only():
    # given the same pair moving apart (velocities reversed), no viscosity acts
    kern = get_kernel("cubic", 1)
    pos = np.array([[0.0, 0.0, 0.0], [R, 0.0, 0.0]])
    vel = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    grid = build_cell_grid(pos, np.array([0, 1]), kern.radius(H), 1)
    o = grid.order
    acc, du, vsig = hydro_forces(
        np.arange(2), pos[o].copy(), vel[o].copy(), np.ones(2), np.full(2, H), np.ones(2),
        np.ones(2), np.ones(2), grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
        kern.code, kern.dim, kern.norm, kern.support, AV_FORMS["monaghan"], ALPHA, BETA, XI)
    back = np.argsort(o)
    assert acc[back, 0][0] == pytest.approx(-2.0 * GRAD_0, rel=1e-13)   # pushed apart
    # du_0 = m p/rho^2 v_01 . grad W = 1 * (-2) * (5/8): expansion cools
    assert du[back][0] == pytest.approx(-2.0 * GRAD_0, rel=1e-13) and du[back][0] < 0
    assert vsig == pytest.approx(1.0 + 1.2 * ALPHA * 1.0, rel=1e-14)
