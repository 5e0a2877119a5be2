"""The viscous torque of a Keplerian shear with nu ~ r^n, against the exact stress.

The quick variant of benchmarks/viscous_torque.py (64 particles per axis, h = 1.2
spacings; the benchmark's docstring defines the windowed torque ratio): the central
form carries the exact torque within 5 % with every kernel, on the perfect lattice
and on each of four lattices jittered by up to 0.3 spacings; the direct form misses
the grad(eta) . sigma part of it.
"""
import numpy as np
import pytest

from benchmark_module import load_benchmark

vt = load_benchmark("viscous_torque")


@pytest.mark.parametrize("kernel", list(vt.KERNELS))
def test_central_form_carries_the_keplerian_torque_with_every_kernel(kernel):
    # given the Keplerian shear on a perfect lattice and on four jittered ones, nu ~ r^n
    for jitter, seeds in ((0.0, (1,)), (0.3, (1, 2, 3, 4))):
        for seed in seeds:
            res = vt.measure("central", kernel, vt.POWERS, 64, jitter, seed)
            for power in vt.POWERS:
                # then the windowed torque is the exact stress's within 5 % (measured:
                # perfect 0.999-1.002, jittered 0.95-1.05 in the worst realisation of n = 0,
                # within 2 % for n = 1 and 1.5)
                ratio = res[power]["total"]
                assert abs(ratio - 1.0) <= 0.05, (jitter, seed, power, ratio)
                # and no particle heats by a negative amount
                assert res[power]["heat_min"] >= 0.0


def test_direct_form_misses_the_grad_eta_torque():
    # given the Keplerian shear on a perfect lattice with the direct form, cubic spline
    res = vt.measure("direct", "cubic", vt.POWERS, 64, 0.0)
    # then constant nu (eta constant on the lattice) gets its torque, but where nu ~ r^n
    # the mean eta_ij misses part of grad(eta) . sigma: measured 0.63 (n = 1), 0.58 (1.5)
    assert abs(res[0.0]["total"] - 1.0) < 0.05
    assert res[1.0]["total"] < 0.7 and res[1.5]["total"] < 0.65


@pytest.mark.parametrize("kernel", ["cubic", "gasper"])
def test_central_form_is_frame_independent(kernel):
    # given the same shear seen from a frame rotating at Omega_f = 3 (v -> v - Omega_f z x r)
    still = vt.measure("central", kernel, (1.5,), 64, 0.3)[1.5]["total"]
    turning = vt.measure("central", kernel, (1.5,), 64, 0.3, frame=3.0)[1.5]["total"]
    # then the torque is the same: x_ij . (Omega_f x x_ij) = 0 for every pair, to rounding
    assert abs(turning - still) < 1e-9 * abs(still)


@pytest.mark.parametrize("kernel", ["cubic", "gaussian", "gasper"])
def test_central_pair_forces_conserve_momentum_angular_momentum_and_energy(kernel):
    # given a jittered lattice with random velocities and random nu, central form
    sim = vt.Simulation(vt.shear_scene("central", kernel, 32, 0.3, eos="ideal"))
    s = sim.store
    rng = np.random.default_rng(3)
    s["velocity"][:, :2] = rng.normal(0.0, 0.1, (s.n, 2))
    visc = sim.term("viscosity")
    base = visc._set_nu
    nus = rng.uniform(0.5e-3, 2e-3, s.n)

    def set_nu(store):
        base(store)
        store["kinematic_viscosity"] = nus

    visc._set_nu = set_nu
    sim.compute_forces()
    m, x, a = s["mass"], s["position"], s["acceleration"]
    heat = np.sum(m * s["du_dt"])
    # then kinetic energy lost = heat gained, every particle heats, and momentum is kept
    work = np.sum(m * np.sum(s["velocity"] * a, axis=1))
    assert heat > 0 and abs(work + heat) < 1e-12 * heat
    assert s["du_dt"].min() >= 0.0
    scale = np.sum(m * np.abs(a[:, :2]).sum(axis=1))
    assert np.abs((m[:, None] * a).sum(axis=0)).max() < 1e-13 * scale
    # and, on the pair loop itself with free edges (in the periodic box the minimum image
    # moves a seam pair's lever arm by a box length): random points, velocities,
    # densities, viscosities and moments, the torques of the pair forces cancel
    from psph.kernels import get_kernel
    from psph.neighbours import build_cell_grid
    from psph.physics.density import NOTHING_KEPT
    from psph.physics.viscosity import central_viscous_forces

    k = get_kernel(kernel, 2, 3.0)
    n = 400
    pos = np.zeros((n, 3))
    pos[:, :2] = rng.uniform(0.0, 1.0, (n, 2))
    h = 0.08
    grid = build_cell_grid(pos, np.arange(n), k.support * h, 2)
    o = grid.order
    p_s = np.ascontiguousarray(pos[o])
    vel = np.zeros((n, 3))
    vel[:, :2] = rng.normal(0.0, 1.0, (n, 2))
    ones = np.ones(n)
    acc, du, _ = central_viscous_forces(
        np.arange(n), p_s, np.ascontiguousarray(vel[o]), ones, ones * h,
        rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n),
        grid.cell_coord, grid.cell_start, grid.dims, grid.offsets, k.code, 2, k.norm,
        k.support, 8.0, *NOTHING_KEPT)
    torque = p_s[:, 0] * acc[:, 1] - p_s[:, 1] * acc[:, 0]
    assert abs(torque.sum()) < 1e-13 * np.abs(torque).sum()
    assert du.min() >= 0.0
