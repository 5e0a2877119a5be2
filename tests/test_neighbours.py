"""Cell-list loops against their brute-force O(N^2) twins, every kernel and dimension."""
import numpy as np
import pytest

from psph.kernels import KERNELS, get_kernel
from psph.neighbours import build_cell_grid, neighbour_counts
from psph.physics.density import density_sum, density_sum_brute
from psph.physics.hydro import AV_FORMS, hydro_forces, hydro_forces_brute


def random_gas(dim, n, seed=3):
    rng = np.random.default_rng(seed)
    pos = np.zeros((n, 3))
    pos[:, :dim] = rng.uniform(0.0, 1.0, (n, dim))
    vel = np.zeros((n, 3))
    vel[:, :dim] = rng.normal(0.0, 0.3, (n, dim))
    mass = rng.uniform(0.5, 1.5, n) / n
    ids = rng.permutation(n).astype(np.int64)
    return pos, vel, mass, ids


def sorted_set(dim, n, kernel, h, k=1):
    pos, vel, mass, ids = random_gas(dim, n)
    grid = build_cell_grid(pos, ids, kernel.radius(h), dim, k)
    o = grid.order
    return grid, pos[o].copy(), vel[o].copy(), mass[o].copy(), np.full(n, h)


def signal_speed_reference(pos, vel, h, c, radius, av, alpha, beta, xi):
    """Signal speeds from the pair formula, all pairs at once in numpy (no cell lists):
    mu_ij = h_i v_ij.x_ij / (r_ij^2 + xi^2 h_i^2) over approaching pairs j != i with
    r_ij < radius (h constant here)."""
    dx = pos[:, None, :] - pos[None, :, :]
    dv = vel[:, None, :] - vel[None, :, :]
    r2 = dx[..., 0] * dx[..., 0] + dx[..., 1] * dx[..., 1] + dx[..., 2] * dx[..., 2]
    vdotx = np.sum(dv * dx, axis=2)
    hi = h[:, None]
    pair = (r2 < radius * radius) & (r2 > 0.0) & (vdotx < 0.0)
    mu = np.where(pair, hi * np.abs(vdotx) / (r2 + (xi * hi) ** 2), 0.0)
    mumax = mu.max(axis=1)
    if av == AV_FORMS["none"]:
        return c + mumax
    return c + 1.2 * (alpha * c + beta * mumax)


CASES = [(name, dim, k) for name in sorted(KERNELS) for dim in (1, 2, 3) for k in (1, 2)]
N_H = {1: (300, 0.01), 2: (600, 0.03), 3: (800, 0.06)}


@pytest.mark.parametrize("name,dim,k", CASES)
def test_cell_density_equals_brute_force(name, dim, k):
    # given random particles, when densities are summed with cells and by brute force
    kern = get_kernel(name, dim)
    n, h = N_H[dim]
    grid, pos, vel, mass, hh = sorted_set(dim, n, kern, h, k)
    t = np.arange(n)
    rho, nngb = density_sum(t, pos, mass, hh, grid.cell_coord, grid.cell_start, grid.dims,
                            grid.offsets, kern.code, kern.dim, kern.norm, kern.support,
                            kern.self_term)
    ref = density_sum_brute(t, pos, mass, hh, kern.code, kern.dim, kern.norm, kern.support,
                            kern.self_term)
    # then they agree to 1e-13 relative (and the test set is not trivially sparse)
    assert np.max(np.abs(rho - ref) / np.abs(ref)) < 1e-13
    assert nngb.mean() > 3
    cnt = neighbour_counts(t, pos, grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
                           kern.radius(h))
    assert np.array_equal(cnt, nngb)


@pytest.mark.parametrize("name,dim,k", CASES)
@pytest.mark.parametrize("av", sorted(AV_FORMS))
def test_cell_forces_equal_brute_force(name, dim, k, av):
    kern = get_kernel(name, dim)
    n, h = N_H[dim]
    grid, pos, vel, mass, hh = sorted_set(dim, n, kern, h, k)
    t = np.arange(n)
    rng = np.random.default_rng(9)
    rho = rng.uniform(0.8, 1.2, n)
    p = rng.uniform(0.5, 1.5, n)
    c = np.sqrt(5 / 3 * p / rho)
    args = (kern.code, kern.dim, kern.norm, kern.support, AV_FORMS[av], 1.0, 2.0, 0.1)
    acc, du, vsig = hydro_forces(t, pos, vel, mass, hh, rho, p, c, grid.cell_coord,
                                 grid.cell_start, grid.dims, grid.offsets, *args)
    acc_b, du_b = hydro_forces_brute(t, pos, vel, mass, hh, rho, p, c, *args)
    scale_a = np.abs(acc_b).max()
    scale_u = np.abs(du_b).max()
    assert np.max(np.abs(acc - acc_b)) / scale_a < 1e-13
    assert np.max(np.abs(du - du_b)) / scale_u < 1e-13
    # and the signal speeds are Monaghan's (1992) c_i + 1.2 (alpha c_i + beta max_j |mu_ij|)
    # (c_i + max_j |mu_ij| without viscosity), mu_ij from its formula in numpy here
    ref = signal_speed_reference(pos, vel, hh, c, kern.radius(h), AV_FORMS[av], 1.0, 2.0, 0.1)
    np.testing.assert_allclose(vsig, ref, rtol=1e-12, atol=0.0)
    # (most particles have an approaching neighbour, so the max_j term is tested)
    base = c if av == "none" else c * (1.0 + 1.2 * 1.0)
    assert np.mean(ref > base) > 0.5


def test_pairwise_forces_conserve_momentum_to_round_off():
    # the symmetric pressure + AV force is antisymmetric pair by pair (constant h)
    kern = get_kernel("gasper", 3, cutoff=3.0)
    n, h = N_H[3]
    grid, pos, vel, mass, hh = sorted_set(3, n, kern, h)
    rng = np.random.default_rng(2)
    rho = rng.uniform(0.8, 1.2, n)
    p = rng.uniform(0.5, 1.5, n)
    acc, du, _ = hydro_forces(np.arange(n), pos, vel, mass, hh, rho, p, np.sqrt(p / rho),
                              grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
                              kern.code, kern.dim, kern.norm, kern.support, 1, 1.0, 2.0, 0.1)
    total = (mass[:, None] * acc).sum(axis=0)
    scale = (mass[:, None] * np.abs(acc)).sum()
    assert np.abs(total).max() / scale < 1e-13
    # and the work done by the forces is returned as heat: sum m (v.a + du) = AV heating >= 0
    power = np.sum(mass * (np.sum(vel * acc, axis=1) + du))
    assert abs(power) / np.sum(mass * np.abs(du)) < 1e-12


def test_order_of_ids_inside_a_cell_decides_summation_order():
    # the grid sorts by (cell, id): the same points with shuffled storage give the same order
    pos, _, _, ids = random_gas(2, 200)
    g1 = build_cell_grid(pos, ids, 0.1, 2)
    perm = np.random.default_rng(0).permutation(200)
    g2 = build_cell_grid(pos[perm], ids[perm], 0.1, 2)
    assert np.array_equal(ids[g1.order], ids[perm][g2.order])


def lexsort_grid(pos, ids, cell_size, dim):
    """The grid's (cell, id) order, cell starts and coordinates the plain numpy way."""
    coord = np.zeros((len(pos), 3), dtype=np.int64)
    coord[:, :dim] = np.floor(pos[:, :dim] / cell_size).astype(np.int64)
    lo = coord.min(axis=0)
    dims = coord.max(axis=0) - lo + 1
    rel = coord - lo
    lin = (rel[:, 2] * dims[1] + rel[:, 1]) * dims[0] + rel[:, 0]
    order = np.lexsort((ids, lin))
    start = np.concatenate(([0], np.cumsum(np.bincount(lin, minlength=int(np.prod(dims))))))
    return order, start, rel[order], dims, lo


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("spread", [1.0, 0.02])  # sparse cells; crowded ones (> 64 rows)
def test_grid_sort_equals_numpy_lexsort(dim, spread):
    # given points with repeated ids and repeated positions (periodic images), in any order
    rng = np.random.default_rng(dim)
    n = 1500
    pos = np.zeros((n, 3))
    pos[:, :dim] = rng.normal(size=(n, dim)) * spread
    pos[:300] = pos[300:600]
    ids = rng.permutation(n)
    ids[:300] = ids[300:600]
    # when the grid sorts them, then it gives numpy's stable (cell, id) order exactly
    grid = build_cell_grid(pos, ids, 0.1, dim)
    order, start, coord, dims, lo = lexsort_grid(pos, ids, 0.1, dim)
    assert np.array_equal(grid.order, order)
    assert np.array_equal(grid.cell_start, start)
    assert np.array_equal(grid.cell_coord, coord)
    assert np.array_equal(grid.dims, dims) and np.array_equal(grid.lo, lo)
