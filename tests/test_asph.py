"""Adaptive h (ASPH): the h solve, the lattice density, pairwise conservation with
random h, the O(N^2) twins, the schemes, resume and bad input.

The loops are called directly on small particle sets (a periodic lattice is
tiled by hand: the central copy is the target set, the copies around it are
its images), the runs on jobs/sod_a.toml's quick preset (501 particles).
"""
import os

import numpy as np
import pytest

from psph.kernels import get_kernel
from psph.neighbours import build_cell_grid
from psph.physics.asph import (CONVERGED, GRAD_H, OUTGREW, SYMMETRISED, SYMMETRISED_OMEGA,
                               density_symmetrised,
                               density_symmetrised_brute, hydro_forces_variable_h,
                               hydro_forces_variable_h_brute, omega_grad_h,
                               solve_smoothing_lengths, solve_smoothing_lengths_brute)
from psph.physics.hydro import MONAGHAN, PRESSURE_MULTIPLIED
from psph.scene import SceneError, load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOD = os.path.join(ROOT, "jobs", "sod_a.toml")
TOL = 1e-8


def tiled_lattice(dim, n, jitter=0.0, seed=1):
    """A unit-density lattice of n^dim points in [0, 1)^dim (spacing 1/n, m = dx^dim),
    tiled 3^dim times; returns positions, masses and the rows of the central copy."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / n
    axes = [(np.arange(n) + 0.5) * dx] * dim
    base = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    base = base + jitter * dx * rng.uniform(-0.5, 0.5, base.shape)
    pos, central = [], None
    shifts = np.stack(np.meshgrid(*[[0, -1, 1]] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    for s in shifts:
        if not s.any():
            central = np.arange(len(pos) * len(base), (len(pos) + 1) * len(base))
        pos.append(base + s)
    p3 = np.zeros((len(shifts) * len(base), 3))
    p3[:, :dim] = np.concatenate(pos)
    return p3, np.full(len(p3), dx ** dim), central


def solve_on(pos, mass, central, kernel, h0, eta, cutoff, cells=1):
    """The solve for the rows ``central`` on a grid of cells cutoff / cells."""
    ids = np.arange(len(pos))
    grid = build_cell_grid(pos, ids, cutoff, kernel.dim, cell_size=cutoff / cells)
    inv = np.empty_like(grid.order)
    inv[grid.order] = np.arange(grid.order.size)
    targets = np.sort(inv[central])
    h = np.full(len(pos), h0)
    out = solve_smoothing_lengths(targets, pos[grid.order], mass[grid.order], h, grid.cell_coord,
                                  grid.cell_start, grid.dims, grid.cell_size, kernel.code,
                                  kernel.dim, kernel.norm, kernel.support, cutoff, eta, TOL, 100)
    return out, grid, targets


@pytest.mark.parametrize("dim, n", [(1, 40), (2, 16), (3, 8)])
@pytest.mark.parametrize("name", ["cubic", "quintic", "wendland_c2", "wendland_c4"])
@pytest.mark.parametrize("cells", [1, 5])
def test_h_solve_holds_rho_h_d_equal_m_eta_d_on_a_jittered_lattice(dim, n, name, cells):
    # given a jittered lattice (unit density, spacing dx) and a guess 30 % off eta dx,
    # on cells of the search radius or of a fifth of it (each particle walking its own)
    k = get_kernel(name, dim)
    eta = 1.2
    pos, mass, central = tiled_lattice(dim, n, jitter=0.3)
    dx = 1.0 / n
    (h, rho, drho, nngb, status, iters), _, _ = solve_on(
        pos, mass, central, k, 1.3 * eta * dx, eta, 2.0 * k.support * eta * dx, cells)
    # then every particle converged, and rho h^d = m eta^d to the tolerance (d * TOL)
    assert np.all(status == CONVERGED)
    assert np.max(np.abs(rho * h**dim / (mass[0] * eta**dim) - 1.0)) < dim * TOL
    assert iters.max() <= 10       # measured 5-8
    # and the O(N^2) twin finds the same h
    hb, rhob, _, sb = solve_smoothing_lengths_brute(
        central, pos, mass, np.full(len(pos), 1.3 * eta * dx), k.code, dim, k.norm, k.support,
        2.0 * k.support * eta * dx, eta, TOL, 100)
    assert np.all(sb == CONVERGED)
    assert np.allclose(np.sort(hb), np.sort(h), rtol=1e-10, atol=0)


@pytest.mark.parametrize("dim, n", [(2, 16), (3, 8)])
def test_h_solve_that_outgrows_its_first_walk_walks_further(dim, n):
    # given a guess 40 % below eta dx: the root lies beyond the first walk (1.25 times
    # the support at the guess), on cells of a fifth of the search radius
    k = get_kernel("cubic", dim)
    eta = 1.2
    pos, mass, central = tiled_lattice(dim, n, jitter=0.3)
    dx = 1.0 / n
    cutoff = 2.0 * k.support * eta * dx
    (h, rho, _, _, status, _), _, _ = solve_on(pos, mass, central, k, 0.6 * eta * dx, eta,
                                               cutoff, 5)
    # then every particle converged, beyond that first walk's cap 0.75 eta dx
    assert np.all(status == CONVERGED)
    assert h.min() > 0.75 * eta * dx
    assert np.max(np.abs(rho * h**dim / (mass[0] * eta**dim) - 1.0)) < dim * TOL
    # and to the same h as the O(N^2) twin, whose cap is the search radius
    hb, _, _, sb = solve_smoothing_lengths_brute(
        central, pos, mass, np.full(len(pos), 0.6 * eta * dx), k.code, dim, k.norm,
        k.support, cutoff, eta, TOL, 100)
    assert np.all(sb == CONVERGED)
    assert np.allclose(np.sort(hb), np.sort(h), rtol=1e-10, atol=0)


#: |rho / rho_true - 1| on the unjittered lattice with the cubic spline, eta = 1.2
#: (measured: 1D 1.76e-3, 2D 2.4e-4, 3D 8.3e-4; bounds 20-40 % above)
LATTICE_DENSITY = {1: 2.2e-3, 2: 3.5e-4, 3: 1.0e-3}


@pytest.mark.parametrize("dim, n", [(1, 40), (2, 16), (3, 8)])
def test_uniform_lattice_reads_its_density_with_the_cubic_at_eta_1_2(dim, n):
    k = get_kernel("cubic", dim)
    pos, mass, central = tiled_lattice(dim, n)
    (h, rho, *_), _, _ = solve_on(pos, mass, central, k, 1.0 / n, 1.2, 2.0 * 2.4 / n)
    err = np.abs(rho - 1.0)
    assert err.max() < LATTICE_DENSITY[dim]
    # the lattice is uniform: one h and one density, h = 1.2 dx (1 + err)^(-1/d)
    assert np.ptp(rho) < 1e-12
    assert abs(h[0] * n / 1.2 - (1.0 / rho[0]) ** (1.0 / dim)) < 1e-7


def test_a_particle_whose_h_outgrows_the_search_reports_it():
    k = get_kernel("cubic", 3)
    pos, mass, central = tiled_lattice(3, 6)
    # a search radius reaching only 1.5 dx: h = 1.2 dx needs support 2.4 dx
    (h, _, _, _, status, _), _, _ = solve_on(pos, mass, central, k, 1.0 / 6, 1.2, 1.5 / 6)
    assert np.all(status == OUTGREW)
    assert np.allclose(h, 1.5 / 6 / 2.0)


def random_gas(n=250, dim=3, seed=7):
    """Random positions in a unit box, h within a factor 2, random v, rho, p, c, Omega."""
    rng = np.random.default_rng(seed)
    pos = np.zeros((n, 3))
    pos[:, :dim] = rng.uniform(0.0, 1.0, (n, dim))
    vel = np.zeros((n, 3))
    vel[:, :dim] = rng.normal(0.0, 1.0, (n, dim))
    h = 0.12 * rng.uniform(0.7, 1.4, n)
    mass = rng.uniform(0.5, 1.5, n) / n
    rho = rng.uniform(0.8, 1.2, n)
    pres = rng.uniform(0.5, 1.5, n)
    cs = rng.uniform(0.8, 1.2, n)
    omega = rng.uniform(0.9, 1.1, n)
    return pos, vel, h, mass, rho, pres, cs, omega


def cell_forces(gas, k, form, av, cells=1):
    """The force loop on cells of the largest support / ``cells``."""
    pos, vel, h, mass, rho, pres, cs, omega = gas
    cutoff = k.support * h.max()
    grid = build_cell_grid(pos, np.arange(len(pos)), cutoff, k.dim, cell_size=cutoff / cells)
    o = grid.order
    targets = np.arange(len(pos))
    acc, dudt, *_ = hydro_forces_variable_h(
        targets, pos[o], vel[o], mass[o], h[o], rho[o], pres[o], cs[o], omega[o],
        grid.cell_coord, grid.cell_start, grid.dims, grid.cell_size, k.code, k.dim, k.norm,
        k.support, form, av, 1.0, 2.0, 0.1)
    return o, acc, dudt


@pytest.mark.parametrize("form", [SYMMETRISED, GRAD_H, SYMMETRISED_OMEGA])
@pytest.mark.parametrize("av", [MONAGHAN, PRESSURE_MULTIPLIED])
def test_random_h_conserves_momentum_and_energy_pair_by_pair(form, av):
    # given a random gas whose h vary by a factor 2 (no two particles alike)
    gas = random_gas()
    k = get_kernel("cubic", 3)
    o, acc, dudt = cell_forces(gas, k, form, av)
    mass, vel = gas[3][o], gas[1][o]
    # then total momentum and total energy do not change, to rounding
    dp = np.sum(mass[:, None] * acc, axis=0)
    scale_p = np.sum(mass[:, None] * np.abs(acc), axis=0)
    assert np.all(np.abs(dp) < 1e-14 * scale_p)
    de = np.sum(mass * dudt) + np.sum(mass * np.sum(vel * acc, axis=1))
    scale_e = np.sum(np.abs(mass * dudt)) + np.sum(np.abs(mass * np.sum(vel * acc, axis=1)))
    assert abs(de) < 1e-14 * scale_e
    # and the forces are not trivially zero
    assert scale_e > 0 and np.all(scale_p > 0)


@pytest.mark.parametrize("form", [SYMMETRISED, GRAD_H, SYMMETRISED_OMEGA])
@pytest.mark.parametrize("cells", [1, 4])
def test_variable_h_forces_and_density_agree_with_their_brute_force_twins(form, cells):
    # on cells of the largest support, and of a quarter of it (h varies by 2: the
    # pairs a particle's own walk misses come from its larger neighbours' walks)
    gas = random_gas(n=200, seed=3)
    pos, vel, h, mass, rho, pres, cs, omega = gas
    k = get_kernel("cubic", 3)
    o, acc, dudt = cell_forces(gas, k, form, MONAGHAN, cells)
    acc_b, dudt_b = hydro_forces_variable_h_brute(
        o, pos, vel, mass, h, rho, pres, cs, omega, k.code, 3, k.norm, k.support, form,
        MONAGHAN, 1.0, 2.0, 0.1)
    scale = np.abs(acc).max()
    assert np.abs(acc - acc_b).max() < 1e-12 * scale
    assert np.abs(dudt - dudt_b).max() < 1e-12 * np.abs(dudt).max()
    cutoff = k.support * h.max()
    grid = build_cell_grid(pos, np.arange(len(pos)), cutoff, 3, cell_size=cutoff / cells)
    rho_c = density_symmetrised(np.arange(len(pos)), pos[o], mass[o], h[o], grid.cell_coord,
                                grid.cell_start, grid.dims, grid.cell_size, k.code, 3, k.norm,
                                k.support)
    rho_b = density_symmetrised_brute(o, pos, mass, h, k.code, 3, k.norm, k.support)
    assert np.allclose(rho_c, rho_b, rtol=1e-13, atol=0)


@pytest.mark.parametrize("form", [SYMMETRISED, GRAD_H])
def test_loops_agree_with_their_twins_when_h_varies_20_fold(form):
    # given a 2D gas whose h spans a factor 20 (log-uniform, as at a thinned free
    # front), on cells of the median support as the simulation makes them
    from psph.physics.asph import cullen_dehnen_sums, symmetric_pairs

    rng = np.random.default_rng(11)
    n = 300
    gas = list(random_gas(n=n, dim=2, seed=13))
    gas[2] = 0.02 * np.exp(rng.uniform(0.0, np.log(20.0), n))
    pos, vel, h, mass, rho, pres, cs, omega = gas
    k = get_kernel("cubic", 2)
    cutoff = k.support * h.max()
    grid = build_cell_grid(pos, np.arange(n), cutoff, 2, cell_size=k.support * np.median(h))
    o = grid.order
    targets = np.arange(n)
    pairs = symmetric_pairs(targets, pos[o], h[o], k.support, grid.cell_size, grid.cell_coord,
                            grid.cell_start, grid.dims)
    # then pairs a particle's own support misses are found (and the loops need them)
    assert pairs[2].size > 0.1 * n
    acc, dudt, *_ = hydro_forces_variable_h(
        targets, pos[o], vel[o], mass[o], h[o], rho[o], pres[o], cs[o], omega[o],
        grid.cell_coord, grid.cell_start, grid.dims, grid.cell_size, k.code, 2, k.norm,
        k.support, form, MONAGHAN, 1.0, 2.0, 0.1, pairs=pairs)
    acc_b, dudt_b = hydro_forces_variable_h_brute(
        o, pos, vel, mass, h, rho, pres, cs, omega, k.code, 2, k.norm, k.support, form,
        MONAGHAN, 1.0, 2.0, 0.1)
    assert np.abs(acc - acc_b).max() < 1e-12 * np.abs(acc).max()
    assert np.abs(dudt - dudt_b).max() < 1e-12 * np.abs(dudt).max()
    rho_c = density_symmetrised(targets, pos[o], mass[o], h[o], grid.cell_coord,
                                grid.cell_start, grid.dims, grid.cell_size, k.code, 2, k.norm,
                                k.support, pairs)
    rho_b = density_symmetrised_brute(o, pos, mass, h, k.code, 2, k.norm, k.support)
    assert np.allclose(rho_c, rho_b, rtol=1e-13, atol=0)
    # and the Cullen-Dehnen sums (a gather) on these cells equal those on one cell
    # holding everything (sorted rows = particles, every row a candidate)
    div_prev = rng.normal(size=n)
    one = build_cell_grid(pos, np.arange(n), cutoff, 2, cell_size=1e3 * cutoff)
    assert np.array_equal(one.order, targets)
    fine = cullen_dehnen_sums(targets, pos[o], vel[o], mass[o], h[o], rho[o], cs[o],
                              div_prev[o], grid.cell_coord, grid.cell_start, grid.dims,
                              grid.cell_size, k.code, 2, k.norm, k.support)
    coarse = cullen_dehnen_sums(targets, pos, vel, mass, h, rho, cs, div_prev,
                                one.cell_coord, one.cell_start, one.dims, one.cell_size,
                                k.code, 2, k.norm, k.support)
    for f, c in zip(fine, coarse):
        assert np.allclose(f, c[o], rtol=1e-12, atol=1e-12 * np.abs(c).max())


def test_equal_h_makes_the_two_forms_and_the_constant_h_loop_agree():
    # with one h everywhere the symmetrised kernel is W(h) and Omega of a uniform h is a
    # number: the A19 loop gives the constant-h loop's forces to rounding
    from psph.physics.hydro import hydro_forces

    pos, vel, h, mass, rho, pres, cs, omega = random_gas(n=200, seed=5)
    h = np.full_like(h, 0.13)
    k = get_kernel("cubic", 3)
    o, acc, dudt = cell_forces((pos, vel, h, mass, rho, pres, cs, omega), k, SYMMETRISED,
                               MONAGHAN)
    cutoff = k.support * 0.13
    grid = build_cell_grid(pos, np.arange(len(pos)), cutoff, 3)
    acc_c, dudt_c, _ = hydro_forces(np.arange(len(pos)), pos[o], vel[o], mass[o], h[o], rho[o],
                                    pres[o], cs[o], grid.cell_coord, grid.cell_start, grid.dims,
                                    grid.offsets, k.code, 3, k.norm, k.support, MONAGHAN, 1.0,
                                    2.0, 0.1)
    assert np.abs(acc - acc_c).max() < 1e-12 * np.abs(acc).max()
    assert np.abs(dudt - dudt_c).max() < 1e-12 * np.abs(dudt).max()


def test_omega_of_a_uniform_lattice_is_one():
    # on an infinite lattice rho(h) barely depends on h: Omega = 1 to the lattice error
    k = get_kernel("cubic", 1)
    pos, mass, central = tiled_lattice(1, 40)
    (h, rho, drho, *_), _, _ = solve_on(pos, mass, central, k, 1.0 / 40, 1.2, 2 * 2.4 / 40)
    assert np.abs(omega_grad_h(h, rho, drho, 1) - 1.0).max() < 0.05


# -- the schemes and runs -------------------------------------------------------
def test_schemes_asph_and_asph_gradh_set_the_adaptive_keys_and_keys_override():
    sc = load_scene(SOD, "quick", ["kernel.scheme=asph"])
    k = sc.kernel
    assert (k.type, k.smoothing, k.adaptive_form, k.self_term) == \
        ("cubic", "adaptive", "symmetrised_omega", "include")
    assert k.eta == 1.2 and k.h_tolerance == 1e-8
    k = load_scene(SOD, "quick", ["kernel.scheme=asph_gradh", "kernel.type=quintic",
                                  "kernel.eta=1.1"]).kernel
    assert (k.type, k.smoothing, k.adaptive_form, k.eta) == ("quintic", "adaptive", "grad_h", 1.1)
    # a later scheme drops the earlier one's keys: sph is constant h again
    assert load_scene(SOD, "quick", ["kernel.scheme=asph", "kernel.scheme=sph"]).kernel \
        .smoothing == "constant"


@pytest.mark.parametrize("overrides, match", [
    (["kernel.eta=0"], "eta = 0.*must be > 0"),
    (["kernel.eta=-1.2"], "eta = -1.2.*must be > 0"),
    (["kernel.eta=0.5"], "eta = 0.5: with kernel 'cubic' in 1D eta must exceed 0.6667"),
    (["kernel.type=gasper"], "adaptive h needs a compact kernel"),
    (["kernel.type=gaussian"], "adaptive h needs a compact kernel"),
    (["kernel.self_term=exclude"], "self term included"),
    (["time.block_steps=true"], "one global time step"),
    (["physics.viscosity=constant", "physics.nu=0.01"],
     "viscosity = 'constant': the physical viscosity runs with constant h only"),
    (["kernel.h_tolerance=0"], "h_tolerance = 0"),
    (["kernel.h_iterations=0"], "h_iterations = 0"),
    (["kernel.adaptive_form=gradh"], "accepted values are 'symmetrised', 'grad_h'"),
])
def test_bad_adaptive_input_is_refused_naming_the_key(overrides, match):
    with pytest.raises(SceneError, match=match):
        load_scene(SOD, "quick", ["kernel.scheme=asph", *overrides])


def test_a_solve_that_cannot_converge_stops_naming_the_particle():
    from psph.simulation import Simulation, SimulationError

    sc = load_scene(SOD, "quick", ["kernel.scheme=asph", "kernel.h_iterations=1"])
    with pytest.raises(SimulationError, match=r"did not converge for particle id \d+ at .* "
                                              r"in 1 iterations.*kernel.h_iterations"):
        Simulation(sc)


#: L1(rho) of the quick Sod A (501 particles, dx = 0.2, t = 23), measured 5.86e-3 (asph:
#: A19 with p / (Omega rho^2)), 6.69e-3 (asph_gradh) and 7.80e-3 (the paper's A19 alone,
#: adaptive_form = symmetrised) with psph compare's norm; the bounds leave 15 %
QUICK_L1 = {"asph": 6.7e-3, "asph_gradh": 7.7e-3, "asph_a19": 9.0e-3}
QUICK_SETS = {"asph": ["kernel.scheme=asph"], "asph_gradh": ["kernel.scheme=asph_gradh"],
              "asph_a19": ["kernel.scheme=asph", "kernel.adaptive_form=symmetrised"]}


def quick_sod_a(tmp_path, sets):
    from psph.io.snapshot import read_snapshot
    from psph.run import run_scene

    sc = load_scene(SOD, "quick", sets)
    run_scene(sc, str(tmp_path), progress=False)
    return sc, read_snapshot(str(tmp_path / "snapshot_0001.h5"))


@pytest.mark.parametrize("scheme", ["asph", "asph_gradh", "asph_a19"])
def test_quick_sod_a_l1_density(tmp_path, scheme):
    from psph.analysis.shocktube import l1_errors

    _, snap = quick_sod_a(tmp_path, QUICK_SETS[scheme])
    assert l1_errors(snap)["density"] < QUICK_L1[scheme]


def lattice_omega_1d(eta):
    """Omega = 1 + h / rho drho/dh of the infinite 1D unit lattice, cubic, rho h = eta."""
    k = get_kernel("cubic", 1)
    r = np.abs(np.arange(-6.0, 7.0))
    h = eta
    for _ in range(100):
        h = eta / np.sum(k.w(r, h))
    eps = 1e-6
    drho = (np.sum(k.w(r, h + eps)) - np.sum(k.w(r, h - eps))) / (2 * eps)
    return 1.0 + h / np.sum(k.w(r, h)) * drho


@pytest.mark.parametrize("eta", [1.2, 1.5])
def test_symmetrised_form_is_a_gas_of_gamma_eff_and_omega_puts_the_shock_back(tmp_path, eta):
    # given the quick Sod A with the paper's A19 and with A19 divided by Omega (asph)
    from psph.analysis.riemann import RiemannSolution
    from psph.analysis.shocktube import measured_shock_position

    sc, a19 = quick_sod_a(tmp_path / "a19", QUICK_SETS["asph_a19"] + [f"kernel.eta={eta}"])
    _, omega = quick_sod_a(tmp_path / "omega", QUICK_SETS["asph"] + [f"kernel.eta={eta}"])
    s, g = sc.setup, sc.eos.gamma
    exact = RiemannSolution(s.rho_left, 0.0, (g - 1) * s.rho_left * s.u_left, s.rho_right, 0.0,
                            (g - 1) * s.rho_right * s.u_right, g, x0=s.x_interface)
    # the A19 run is the exact solution of a gas with gamma_eff = 1 + Omega (gamma - 1),
    # Omega of the 1D lattice at this eta (1.0204 at 1.2: +0.32 ahead; 0.9852 at 1.5: -0.23)
    ge = 1.0 + lattice_omega_1d(eta) * (g - 1)
    eff = RiemannSolution(s.rho_left, 0.0, (ge - 1) * s.rho_left * s.u_left, s.rho_right, 0.0,
                          (ge - 1) * s.rho_right * s.u_right, ge, x0=s.x_interface)
    t = a19.time
    x_a19, x_omega = measured_shock_position(a19), measured_shock_position(omega)
    # then the A19 shock is off by what gamma_eff predicts, measured against the Omega run
    # (which carries the same smearing: measured 0.289 against 0.321 at eta 1.2, -0.248
    # against -0.234 at 1.5), and the Omega run's shock is within 0.1 of the exact one
    # (measured -0.043 and -0.035; A19: +0.246 and -0.283)
    predicted = eff.shock_position(t) - exact.shock_position(t)
    assert abs(predicted) > 0.2
    assert abs((x_a19 - x_omega) - predicted) < 0.05
    assert abs(x_omega - exact.shock_position(t)) < 0.1


def test_adaptive_resume_is_bitwise_identical_to_a_straight_run(tmp_path):
    from psph.io.checkpoint import list_checkpoints, read_checkpoint
    from psph.run import resume_run, run_scene

    sc = load_scene(SOD, "quick", ["kernel.scheme=asph_gradh"])
    straight, split = str(tmp_path / "straight"), str(tmp_path / "split")
    run_scene(sc, straight, steps=40, progress=False)
    run_scene(sc, split, steps=20, progress=False)
    resume_run(split, steps=40, progress=False)
    a, b = (read_checkpoint(list_checkpoints(os.path.join(d, "checkpoints"))[-1])
            for d in (straight, split))
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt) == (40, a.time, a.dt)
    assert "omega" in a.arrays and "smoothing_length" in a.arrays
    for key in a.arrays:
        assert a.arrays[key].tobytes() == b.arrays[key].tobytes(), key
    # h did adapt: the shock compressed some particles' h
    assert np.ptp(a.arrays["smoothing_length"]) > 0.05 * a.arrays["smoothing_length"].max()


def test_h_grown_past_the_periodic_box_stops_with_the_fix(tmp_path):
    # given a periodic 1D lattice of 8 particles whose eta makes 2 h (with the ghost
    # margin) longer than the box, then the run stops in one line naming the fix
    from psph.simulation import Simulation, SimulationError

    path = tmp_path / "lat.toml"
    path.write_text('[scene]\nname = "lat"\ndimension = 1\nend_time = 1.0\n'
                    '[kernel]\nscheme = "asph"\nh = 0.1\neta = 3.5\n'
                    '[boundaries]\nperiodic = ["x"]\n'
                    '[setup]\nkind = "lattice"\nn_per_axis = 8\n')
    with pytest.raises(SimulationError, match="more than a periodic length of the box .*"
                       "enlarge the periodic box .* or lower kernel.eta"):
        Simulation(load_scene(path)).step()


@pytest.mark.parametrize("sets, bias", [(["kernel.scheme=asph"], 1.0017642319400388),
                                        (["kernel.scheme=asph", "kernel.eta=1.1"],
                                         1.0003830414366128),
                                        (["kernel.scheme=sph", "kernel.h=0.3"], None)])
def test_summation_masses_make_the_tube_read_its_states(sets, bias):
    # given the quick Sod A with [setup] summation_masses = true (masses divided by the
    # lattice bias b of the kernel at the run's h / dx), and without
    from psph.setups.shock_tube import lattice_bias, spacing
    from psph.simulation import Simulation

    on = load_scene(SOD, "quick", sets + ["setup.summation_masses=true"])
    b = lattice_bias(on.kernel, spacing(on.setup))
    if bias is not None:
        # the lattice sum of the cubic at eta 1.2 / 1.1 (h = 1.198 / 1.100 dx)
        assert b == pytest.approx(bias, rel=1e-12)
    for sc, want in ((on, 1.0), (load_scene(SOD, "quick", sets), b)):
        sim = Simulation(sc)
        s, st = sim.store, sc.setup
        x = s["position"][:, 0]
        far = 4.0 * float(np.max(s["smoothing_length"])) * 2.0
        inner = ~s["fixed"] & (np.abs(x - st.x_interface) > far) & \
            (x > st.x_min + st.n_fixed * spacing(st) + far) & \
            (x < st.x_max - st.n_fixed * spacing(st) - far)
        rho0 = np.where(x < st.x_interface, st.rho_left, st.rho_right)
        # then away from walls and diaphragm the summation density reads b rho without the
        # option and rho with it, to 1e-12 (a uniform lattice: every particle sees the sum)
        assert inner.sum() > 100
        assert np.max(np.abs(s["density"][inner] / rho0[inner] - want)) < 1e-12


@pytest.mark.parametrize("self_term", ["volume", "shepard"])
def test_summation_masses_refuse_the_gasper_density_corrections(self_term):
    # (the gasper scheme's own form is the Shepard density, the volume self term an option)
    from psph.scene import SceneError

    with pytest.raises(SceneError, match=f"summation_masses = true with .*self_term = "
                                         f"'{self_term}'"):
        load_scene(SOD, "quick", ["kernel.scheme=gasper", f"kernel.self_term={self_term}",
                                  "setup.summation_masses=true"])
