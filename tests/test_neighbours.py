"""Cell-list loops against their brute-force O(N^2) twins, every kernel and dimension."""
import numpy as np
import pytest

from psph.kernels import KERNELS, get_kernel
from psph.neighbours import build_cell_grid, neighbour_counts
from psph.physics.density import density_sum, density_sum_brute, density_sum_keep
from psph.physics.hydro import AV_FORMS, hydro_forces, hydro_forces_brute, hydro_forces_kept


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


@pytest.mark.parametrize("name,dim,k", [c for c in CASES if c[2] == 1] + [("cubic", 3, 2)])
def test_rows_kept_by_the_density_pass_give_the_force_pass_the_same_bits(name, dim, k):
    # given the density pass keeping each target's selected rows (targets a subset, with
    # per-particle h and a coincident pair), when the force pass reads them instead of
    # selecting its own
    kern = get_kernel(name, dim)
    n, h = N_H[dim]
    pos, vel, mass, ids = random_gas(dim, n)
    pos[5] = pos[6]
    grid = build_cell_grid(pos, ids, kern.radius(h), dim, k)
    o = grid.order
    pos, vel, mass = pos[o].copy(), vel[o].copy(), mass[o].copy()
    hh = h * np.random.default_rng(4).uniform(0.7, 1.0, n)
    t = np.arange(0, n, 3)
    dargs = (pos, mass, hh, grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
             kern.code, kern.dim, kern.norm, kern.support, kern.self_term)
    rho, nngb = density_sum(t, *dargs)
    rho_k, nngb_k, start, rows = density_sum_keep(t, *dargs, np.empty(200 * n, np.int32))
    # then the densities are bitwise those of the plain pass, the rows kept are each
    # target's rows within its support (itself included) in ascending sorted order
    assert rho_k.tobytes() == rho.tobytes() and np.array_equal(nngb_k, nngb)
    assert start.size == t.size + 1 and rows.size == start[-1]
    for q, i in enumerate(t[:40]):
        r = kern.support * hh[i]
        d2 = np.sum((pos[:, :dim] - pos[i, :dim]) ** 2, axis=1)
        want = np.flatnonzero(d2 < r * r)
        assert np.array_equal(rows[start[q]:start[q + 1]], want)
    # and so are the forces, for every AV form
    rng = np.random.default_rng(9)
    rho = rng.uniform(0.8, 1.2, n)
    p = rng.uniform(0.5, 1.5, n)
    c = np.sqrt(5 / 3 * p / rho)
    for av in sorted(AV_FORMS):
        fargs = (pos, vel, mass, hh, rho, p, c, grid.cell_coord, grid.cell_start, grid.dims,
                 grid.offsets, kern.code, kern.dim, kern.norm, kern.support, AV_FORMS[av],
                 1.0, 2.0, 0.1)
        plain = hydro_forces(t, *fargs)
        kept = hydro_forces_kept(t, *fargs, start, rows)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(plain, kept))


def test_density_pass_keeps_nothing_when_its_buffer_is_too_small():
    # given a buffer with room for fewer rows than the targets have, then nothing is kept
    # (the force pass selects again) and the densities are unchanged
    kern = get_kernel("cubic", 3)
    n, h = N_H[3]
    grid, pos, vel, mass, hh = sorted_set(3, n, kern, h)
    t = np.arange(n)
    dargs = (pos, mass, hh, grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
             kern.code, kern.dim, kern.norm, kern.support, kern.self_term)
    rho, _ = density_sum(t, *dargs)
    rho_k, _, start, rows = density_sum_keep(t, *dargs, np.empty(5 * n, np.int32))
    assert start.size == 0 and rows.size == 0
    assert rho_k.tobytes() == rho.tobytes()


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


@pytest.mark.parametrize("kernel", ["gasper", "cubic"])
def test_steps_with_and_without_kept_rows_are_bitwise_equal(kernel,
                                                            with_and_without_kept_rows):
    # given the bench lattice (3D, periodic, Monaghan AV), when it runs 3 steps with the
    # density pass's rows kept for the force pass and with nothing kept (budget 0)
    from psph.bench_step import step_scene
    from psph.simulation import Simulation

    kept, plain = with_and_without_kept_rows(
        lambda: Simulation(step_scene(3, 12**3, kernel, 3.0, 60)), 3)
    # then every field is the same to the last bit
    for name in ("position", "velocity", "internal_energy", "density", "acceleration"):
        assert kept[name].tobytes() == plain[name].tobytes(), name


@pytest.mark.parametrize("shape,dtype", [((7,), np.float64), ((7, 3), np.float64),
                                         ((7,), np.int64), ((7,), np.bool_),
                                         ((7, 2), np.int32)])
def test_take_sorted_is_the_concatenated_gather(shape, dtype):
    # given owned and ghost rows and an order over both, then take_sorted equals
    # np.concatenate(...)[order] element for element (and in dtype and shape)
    from psph.neighbours import take_sorted

    rng = np.random.default_rng(1)
    a = (rng.normal(size=shape) * 100).astype(dtype)
    b = (rng.normal(size=(4,) + shape[1:]) * 100).astype(dtype)
    order = rng.permutation(11)
    ref = np.concatenate((a, b))[order]
    out = take_sorted(a, b, order)
    assert out.dtype == ref.dtype and out.shape == ref.shape
    assert out.tobytes() == ref.tobytes()
    assert take_sorted(a, b[:0], order[order < 7]).tobytes() == a[order[order < 7]].tobytes()
