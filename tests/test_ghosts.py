"""Serial tests of ghost selection, and of the one-rank exchange paths."""

import itertools

import numpy as np
import pytest

from psph.decomposition import (exchange_arrays, ghost_candidates, ghost_exchange_plan, migrate,
                                orb_decompose)


def ghosts_naive(positions, box_lo, box_hi, cutoff, periods, exclude_inside):
    """Brute-force twin of ghost_candidates: every particle, every image."""
    d = positions.shape[1]
    choices = [(-L, 0.0, L) if L > 0 else (0.0,) for L in periods]
    indices, shifts = [], []
    for i, p in enumerate(positions):
        for shift in itertools.product(*choices):
            y = p + np.array(shift)
            excess = np.maximum(np.maximum(box_lo - y, y - box_hi), 0.0)
            dist2 = float(np.sum(excess**2))
            inside = dist2 == 0.0
            if dist2 < cutoff**2 and not (exclude_inside and inside and not any(shift)):
                indices.append(i)
                shifts.append(shift)
    return np.array(indices, dtype=np.int64), np.array(shifts, dtype=np.float64).reshape(-1, d)


PERIODIC_CASES = {
    1: [[0.0], [1.0]],
    2: [[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]],
    3: [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]],
}
CASES = [(d, L) for d, periods in PERIODIC_CASES.items() for L in periods]


@pytest.mark.parametrize("exclude_inside", [True, False])
@pytest.mark.parametrize("d, periods", CASES)
def test_ghosts_equal_brute_force(d, periods, exclude_inside):
    # given particles wrapped into the periodic window and a box touching
    # the low edge of the domain (so periodic images matter)
    rng = np.random.default_rng(10 + d)
    extent = np.where(np.array(periods) > 0, periods, 1.0)
    x = rng.random((300, d)) * extent
    box_lo, box_hi = np.zeros(d), 0.4 * extent
    # when selecting ghosts within 0.15
    got_i, got_s = ghost_candidates(x, box_lo, box_hi, 0.15, periods, exclude_inside)
    want_i, want_s = ghosts_naive(x, box_lo, box_hi, 0.15, np.array(periods), exclude_inside)
    # then the selection equals the brute force exactly, in the same order
    assert got_i.dtype == np.int64 and got_s.dtype == np.float64
    assert np.array_equal(got_i, want_i)
    assert np.array_equal(got_s, want_s)
    if any(periods):
        assert np.any(got_s != 0.0), "the case must exercise periodic images"


def test_order_is_by_index_then_shift():
    # given a small fully periodic box where particles have several images
    x = np.random.default_rng(11).random((200, 3))
    idx, shift = ghost_candidates(x, [0.3] * 3, [0.7] * 3, 0.45, [1.0, 1.0, 1.0])
    # then rows are sorted by index, then by the shift vector
    keys = np.column_stack((idx, shift))
    order = np.lexsort(keys.T[::-1])
    assert np.array_equal(order, np.arange(len(idx)))
    assert len(np.unique(keys, axis=0)) == len(idx)
    assert np.any(np.bincount(idx) > 1)


def test_particles_exactly_at_the_cutoff_are_not_ghosts():
    # given points at distance exactly 0.25 and just inside it (binary-exact)
    x = np.array([[1.25], [1.2499999999999998], [0.0]])
    idx, _ = ghost_candidates(x, [0.0], [1.0], 0.25)
    assert np.array_equal(idx, [1])


def test_no_particles_gives_empty_arrays():
    idx, shift = ghost_candidates(np.empty((0, 2)), [0, 0], [1, 1], 0.1, [1.0, 1.0])
    assert idx.shape == (0,) and shift.shape == (0, 2)


@pytest.mark.parametrize(
    "kwargs, message",
    [({"cutoff": 0.0}, "cutoff"), ({"cutoff": 2.0, "periodic_lengths": [1.0, 0.0]}, "periodic"),
     ({"box_lo": [0.0]}, "box_lo"), ({"periodic_lengths": [-1.0, 0.0]}, ">= 0")],
)
def test_invalid_ghost_input_is_refused(kwargs, message):
    args = {"positions": np.zeros((4, 2)), "box_lo": [0.0, 0.0], "box_hi": [1.0, 1.0], "cutoff": 0.1}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        ghost_candidates(**args)


def test_one_rank_exchange_returns_the_periodic_self_images():
    # given one rank owning a periodic unit square
    rng = np.random.default_rng(12)
    x = rng.random((500, 2))
    ids = rng.permutation(500).astype(np.int64)
    mass = rng.random(500)
    tree = orb_decompose(None, x, np.ones(500), [0, 0], [1, 1], nranks=1)
    # when planning and exchanging ghosts serially
    plan = ghost_exchange_plan(None, tree, x, 0.1, [1.0, 1.0])
    ghosts = exchange_arrays(None, plan, {"positions": x, "ids": ids, "mass": mass})
    # then the ghosts are exactly the shifted images of the selection
    want_i, want_s = ghost_candidates(x, [0, 0], [1, 1], 0.1, [1.0, 1.0])
    assert np.all(np.any(want_s != 0.0, axis=1))
    assert np.array_equal(plan.send_counts, [len(want_i)]) and plan.n_recv == len(want_i)
    assert np.array_equal(ghosts["positions"], x[want_i] + want_s)
    assert np.array_equal(ghosts["ids"], ids[want_i])
    assert np.array_equal(ghosts["mass"], mass[want_i])
    assert list(ghosts) == ["positions", "ids", "mass"]


def test_one_rank_migrate_keeps_everything_sorted_by_id():
    rng = np.random.default_rng(13)
    x = rng.random((100, 3))
    ids = rng.permutation(100).astype(np.int64)
    tree = orb_decompose(None, x, np.ones(100), [0] * 3, [1] * 3, nranks=1)
    out = migrate(None, tree, {"positions": x, "ids": ids})
    assert np.array_equal(out["ids"], np.arange(100))
    assert np.array_equal(out["positions"], x[np.argsort(ids)])


def test_serial_exchange_refuses_a_multi_box_tree():
    x = np.random.default_rng(14).random((50, 2))
    tree = orb_decompose(None, x, np.ones(50), [0, 0], [1, 1], nranks=2)
    with pytest.raises(ValueError, match="one rank"):
        ghost_exchange_plan(None, tree, x, 0.1)
    with pytest.raises(ValueError, match="one rank"):
        migrate(None, tree, {"positions": x})
