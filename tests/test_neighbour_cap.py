"""The neighbour cap (paper section 5.3, psph.physics.capped).

Given a particle set and a cap K, the pairs summed are those with r^2 below
max(R_i^2, R_j^2), R_i^2 halfway between particle i's K-th nearest distance and
the next larger one: tested against that rule written in numpy over all pairs,
with the density to round-off; momentum is conserved to 1e-12 on the 3D Sod
tube (issue 9's acceptance); a cap above every neighbour count gives the
uncapped run bit for bit; the cap refuses the terms it does not run with.
"""
import os

import numpy as np
import pytest

from psph.kernels import get_kernel
from psph.neighbours import build_cell_grid
from psph.physics.capped import cap_radii2, density_capped
from psph.scene import SceneError, load_scene
from psph.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOD3D = os.path.join(ROOT, "jobs", "sod_3d.toml")


def reference_density(pos, mass, h, kern, cap):
    """rho_i over the capped pair set, from the rule itself (numpy, every pair)."""
    d = pos[:, None, :] - pos[None, :, :]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    cut2 = (kern.support * h) ** 2
    n = len(pos)
    big = np.empty(n)
    for i in range(n):
        inside = np.sort(r2[i][(r2[i] < cut2) & (np.arange(n) != i)])
        big[i] = cut2
        if inside.size > cap:
            kth = inside[cap - 1]
            later = inside[cap:][inside[cap:] > kth * (1 + 1e-9)]
            if later.size:
                big[i] = 0.5 * (kth + later[0])
    keep = (r2 < cut2) & (r2 <= np.maximum(big[:, None], big[None, :]))
    np.fill_diagonal(keep, False)
    w = np.where(keep, kern.w(np.sqrt(np.where(keep, r2, 1.0)), h), 0.0)
    return (w * mass[None, :]).sum(axis=1), keep


@pytest.mark.parametrize("cap", [5, 20, 40])
def test_density_over_the_capped_set_equals_the_rule(cap):
    rng = np.random.default_rng(3)
    n, h = 600, 0.08
    pos = rng.uniform(0.0, 1.0, (n, 3))
    mass = rng.uniform(0.5, 1.5, n) / n
    kern = get_kernel("gasper", 3, 3.0)
    grid = build_cell_grid(pos, np.arange(n), kern.support * h, 3, 1)
    p, m = np.ascontiguousarray(pos[grid.order]), np.ascontiguousarray(mass[grid.order])
    hh = np.full(n, h)
    targets = np.arange(n)
    r2cap = cap_radii2(targets, p, hh, grid.cell_coord, grid.cell_start, grid.dims,
                       grid.offsets, kern.support, cap)
    rho, nngb = density_capped(targets, p, m, hh, r2cap, grid.cell_coord, grid.cell_start,
                               grid.dims, grid.offsets, kern.code, 3, kern.norm, kern.support,
                               False)
    ref, keep = reference_density(p, m, h, kern, cap)
    np.testing.assert_allclose(rho, ref, rtol=1e-13)
    assert np.array_equal(nngb, keep.sum(axis=1))
    assert np.array_equal(keep, keep.T)                      # the pair set is symmetric
    inside = ((p[:, None] - p[None]) ** 2).sum(-1) < (kern.support * h) ** 2
    assert np.all(nngb >= np.minimum(cap, inside.sum(axis=1) - 1))


def test_momentum_is_conserved_on_the_3d_sod_tube(tmp_path):
    # the quick 3D tube, GASPHER l = 3 (about 300 neighbours inside the cutoff), capped at 40
    scene = load_scene(SOD3D, "quick", ["kernel.scheme=gasper", "kernel.neighbour_cap=40"])
    sim = Simulation(scene)
    s = sim.store
    for _ in range(20):
        sim.step()
        m, a = s["mass"][:, None], s["acceleration"]
        assert np.abs((m * a).sum(axis=0)).max() <= 1e-12 * np.abs(m * a).sum()
    assert s["neighbours"].min() >= 40 and s["neighbours"].max() < 100


def test_a_cap_above_every_neighbour_count_is_the_uncapped_run():
    runs = []
    for cap in (0, 10_000):
        sim = Simulation(load_scene(SOD3D, "quick", ["kernel.scheme=gasper",
                                                     f"kernel.neighbour_cap={cap}"]))
        for _ in range(3):
            sim.step()
        runs.append({k: sim.store[k].tobytes() for k in ("position", "velocity", "density",
                                                         "internal_energy")})
    assert runs[0] == runs[1]


@pytest.mark.parametrize("setting, what", [
    ("kernel.scheme=asph", "kernel.smoothing = 'adaptive'"),
    ("physics.conduction=1.0", "physics.conduction > 0"),
    ("time.block_steps=true", "time.block_steps = true"),
])
def test_the_cap_refuses_what_it_does_not_run_with(setting, what):
    with pytest.raises(SceneError, match=f"neighbour_cap = 40 with {what}: the cap runs with"):
        load_scene(SOD3D, "quick", ["kernel.neighbour_cap=40", setting])
