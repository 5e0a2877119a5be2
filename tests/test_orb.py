"""Serial tests of the ORB decomposition (comm=None, virtual ranks)."""

import numpy as np
import pytest

from psph.decomposition import load_imbalance, orb_decompose

RANK_COUNTS = (2, 3, 4, 7)


def uniform_cube(n=20_000, seed=1):
    rng = np.random.default_rng(seed)
    return rng.random((n, 3)), np.zeros(3), np.ones(3)


def thin_disc(n=20_000, seed=2):
    """Centrally concentrated: exponential surface density, thin in z."""
    rng = np.random.default_rng(seed)
    r = np.minimum(rng.exponential(0.1, n), 0.99)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    z = np.clip(rng.normal(0.0, 0.01, n), -0.099, 0.099)
    x = np.column_stack((r * np.cos(phi), r * np.sin(phi), z))
    return x, np.array([-1.0, -1.0, -0.1]), np.array([1.0, 1.0, 0.1])


def box_containing(tree, points):
    """Brute-force twin of OrbTree.owner for points inside the domain:
    the unique box with lo <= p < hi on every axis (p <= hi on the domain's
    upper face)."""
    lo, hi = tree.boxes[:, 0][None], tree.boxes[:, 1][None]
    p = points[:, None, :]
    upper_face = (p == hi) & (hi == tree.domain_hi)
    inside = np.all((lo <= p) & ((p < hi) | upper_face), axis=2)
    assert np.all(inside.sum(axis=1) == 1), "boxes must not overlap or leave holes"
    return np.argmax(inside, axis=1)


@pytest.mark.parametrize("nranks", RANK_COUNTS)
@pytest.mark.parametrize("make_set", [uniform_cube, thin_disc], ids=["uniform", "disc"])
def test_unit_weights_balance_counts_within_one_percent(make_set, nranks):
    # given 20 000 particles with unit weights
    x, lo, hi = make_set()
    # when decomposed for nranks virtual ranks
    tree = orb_decompose(None, x, np.ones(len(x)), lo, hi, nranks=nranks)
    counts = np.bincount(tree.owner(x), minlength=nranks)
    # then every rank holds the same count to within 1 %
    assert counts.sum() == len(x)
    assert counts.max() / counts.min() <= 1.01
    assert load_imbalance(None, counts) <= 1.01


@pytest.mark.parametrize("nranks", RANK_COUNTS)
def test_boxes_tile_the_domain_and_owner_matches_brute_force(nranks):
    # given a decomposition of the disc set
    x, lo, hi = thin_disc(5_000)
    tree = orb_decompose(None, x, np.ones(len(x)), lo, hi, nranks=nranks)
    # then the boxes lie in the domain and their volumes add up to it
    assert tree.boxes.shape == (nranks, 2, 3)
    assert np.all(tree.boxes[:, 0] >= lo) and np.all(tree.boxes[:, 1] <= hi)
    assert np.all(tree.boxes[:, 0] <= tree.boxes[:, 1])
    volumes = np.prod(tree.boxes[:, 1] - tree.boxes[:, 0], axis=1)
    assert volumes.sum() == pytest.approx(np.prod(hi - lo), rel=1e-12)
    # and owner() agrees with the brute-force box lookup, on particles, on
    # random points and on box corners (which lie exactly on cuts)
    rng = np.random.default_rng(3)
    corners = np.concatenate((tree.boxes[:, 0], tree.boxes[:, 1]))
    points = np.concatenate((x, lo + (hi - lo) * rng.random((5_000, 3)), corners))
    assert np.array_equal(tree.owner(points), box_containing(tree, points))
    # and a box's lower corner belongs to that box (cuts go to the upper side)
    assert np.array_equal(tree.owner(tree.boxes[:, 0]), np.arange(nranks))


def test_same_global_set_in_any_order_gives_identical_boxes():
    # given one particle set, with weights, and a shuffled copy of it
    x, lo, hi = thin_disc(10_000)
    w = np.random.default_rng(4).uniform(1.0, 50.0, len(x))
    perm = np.random.default_rng(5).permutation(len(x))
    # when both are decomposed
    a = orb_decompose(None, x, w, lo, hi, nranks=7)
    b = orb_decompose(None, x[perm], w[perm], lo, hi, nranks=7)
    # then the boxes are the same bit for bit
    assert np.array_equal(a.boxes, b.boxes)
    assert np.array_equal(a.node_cut, b.node_cut)


@pytest.mark.parametrize("nranks", RANK_COUNTS)
def test_weighted_cost_is_balanced(nranks):
    # given non-uniform costs (e.g. neighbour counts growing with density)
    x, lo, hi = uniform_cube()
    w = 1.0 + 4.0 * x[:, 0] ** 2
    # when decomposed
    tree = orb_decompose(None, x, w, lo, hi, nranks=nranks)
    cost = np.bincount(tree.owner(x), weights=w, minlength=nranks)
    # then the cost, not the count, is balanced
    assert load_imbalance(None, cost) <= 1.01


@pytest.mark.parametrize("d", [1, 2])
def test_lower_dimensions_balance(d):
    # given a 1D or 2D uniform set
    x = np.random.default_rng(6).random((3_001, d))
    # when decomposed for 7 ranks
    tree = orb_decompose(None, x, np.ones(len(x)), np.zeros(d), np.ones(d), nranks=7)
    counts = np.bincount(tree.owner(x), minlength=7)
    # then counts differ by at most one particle per level of the tree
    assert counts.sum() == len(x)
    assert counts.max() - counts.min() <= 3


@pytest.mark.parametrize("n", [0, 1, 3])
def test_more_ranks_than_particles_leaves_empty_boxes(n):
    # given fewer particles than ranks
    x = np.random.default_rng(7).random((n, 3))
    # when decomposed for 7 ranks
    tree = orb_decompose(None, x, np.ones(n), np.zeros(3), np.ones(3), nranks=7)
    counts = np.bincount(tree.owner(x), minlength=7)
    # then no rank holds more than one particle and the boxes still tile
    assert counts.sum() == n and counts.max() <= 1
    volumes = np.prod(tree.boxes[:, 1] - tree.boxes[:, 0], axis=1)
    assert volumes.sum() == pytest.approx(1.0, rel=1e-12)


def test_cuts_fall_between_distinct_coordinates_on_a_lattice():
    # given a 1D lattice of 10 points, every point duplicated (exact ties)
    x = np.repeat(np.arange(10.0) + 0.5, 2)[:, None]
    # when decomposed for 3 ranks
    tree = orb_decompose(None, x, np.ones(len(x)), [0.0], [10.0], nranks=3)
    # then cuts lie midway between lattice points, so tied particles share
    # a rank, and the counts are the closest to 20/3 the lattice allows
    assert np.all(np.isin(tree.node_cut, np.arange(1.0, 10.0)))
    assert np.array_equal(np.bincount(tree.owner(x), minlength=3), [6, 6, 8])


def test_points_outside_the_domain_go_to_the_nearest_box():
    # given a decomposition of the unit cube
    x, lo, hi = uniform_cube(2_000)
    tree = orb_decompose(None, x, np.ones(len(x)), lo, hi, nranks=7)
    # when asking for the owner of points outside it
    outside = np.random.default_rng(8).uniform(-1.0, 2.0, (500, 3))
    owner = tree.owner(outside)
    # then each goes to a box at the smallest distance
    excess = np.maximum(tree.boxes[None, :, 0] - outside[:, None],
                        outside[:, None] - tree.boxes[None, :, 1]).clip(min=0.0)
    dist = np.sqrt((excess**2).sum(axis=2))
    assert np.allclose(dist[np.arange(len(outside)), owner], dist.min(axis=1), rtol=0, atol=1e-15)


def test_one_rank_gets_the_whole_domain():
    x, lo, hi = uniform_cube(100)
    tree = orb_decompose(None, x, np.ones(100), lo, hi, nranks=1)
    assert np.array_equal(tree.boxes[0], np.stack((lo, hi)))
    assert np.array_equal(tree.owner(x), np.zeros(100, dtype=np.int64))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"nranks": None}, "nranks"),
        ({"weights": -np.ones(10)}, "non-negative"),
        ({"weights": np.ones(9)}, "shape"),
        ({"domain_hi": [0.0, 1.0, 1.0]}, "domain"),
        ({"positions": np.full((10, 3), np.nan)}, "finite"),
    ],
)
def test_invalid_input_is_refused(kwargs, message):
    args = {"positions": np.zeros((10, 3)), "weights": np.ones(10), "domain_lo": np.zeros(3),
            "domain_hi": np.ones(3), "nranks": 2}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        orb_decompose(None, **args)


def test_load_imbalance_is_max_over_mean():
    assert load_imbalance(None, [1.0, 2.0, 3.0]) == 1.5
    assert load_imbalance(None, [0.0, 0.0]) == 1.0
