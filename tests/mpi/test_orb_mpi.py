"""MPI tests of ORB, migration and ghost exchange (any rank count >= 1).

Run: mpirun -n 2 .venv/bin/python -m pytest --with-mpi tests/mpi/test_orb_mpi.py
Every rank builds the same global set from a seed and keeps a share of it,
so each result can be checked against the serial computation on the whole.
"""

import numpy as np
import pytest

from psph.decomposition import (exchange_arrays, ghost_candidates, ghost_exchange_plan,
                                load_imbalance, migrate, orb_decompose)

LO, HI = np.zeros(3), np.ones(3)


def world():
    from mpi4py import MPI

    return MPI.COMM_WORLD


def gathered(comm, local):
    """All ranks' rows, in rank order (pickled allgather: tests only)."""
    return np.concatenate(comm.allgather(local))


def global_set(kind, n=6_000, seed=21):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        x = rng.random((n, 3))
    else:  # centrally concentrated, thin disc in the middle of the box
        r = np.minimum(rng.exponential(0.08, n), 0.49)
        phi = rng.uniform(0.0, 2.0 * np.pi, n)
        x = np.column_stack((0.5 + r * np.cos(phi), 0.5 + r * np.sin(phi),
                             np.clip(0.5 + rng.normal(0.0, 0.01, n), 0.0, 1.0)))
    return x, rng.uniform(1.0, 10.0, n), np.arange(n, dtype=np.int64)


def share(n, layout, rank, size, seed=22):
    """Mask of the global rows this rank holds."""
    if layout == "random":
        home = np.random.default_rng(seed).integers(0, size, n)
    elif layout == "all_on_rank0":
        home = np.zeros(n, dtype=np.int64)
    else:  # "last_rank_empty": contiguous blocks over the first size-1 ranks
        home = np.arange(n) * max(size - 1, 1) // max(n, 1)
    return home == rank


def sorted_records(ids, positions):
    order = np.lexsort((positions[:, 2], positions[:, 1], positions[:, 0], ids))
    return ids[order], positions[order]


@pytest.mark.mpi
@pytest.mark.parametrize("layout", ["random", "all_on_rank0", "last_rank_empty"])
@pytest.mark.parametrize("kind", ["uniform", "disc"])
def test_parallel_boxes_equal_serial_boxes(kind, layout):
    # given one global weighted set spread over the ranks in some layout
    comm = world()
    x, w, _ = global_set(kind)
    mine = share(len(x), layout, comm.rank, comm.size)
    # when decomposed collectively, and serially on the whole set
    parallel = orb_decompose(comm, x[mine], w[mine], LO, HI)
    serial = orb_decompose(None, x, w, LO, HI, nranks=comm.size)
    # then the trees are identical bit for bit
    assert np.array_equal(parallel.boxes, serial.boxes)
    assert np.array_equal(parallel.node_cut, serial.node_cut)
    assert np.array_equal(parallel.node_axis, serial.node_axis)


@pytest.mark.mpi
def test_unit_weight_counts_balance_in_parallel():
    comm = world()
    x, _, _ = global_set("disc", n=20_000)
    mine = share(len(x), "random", comm.rank, comm.size)
    tree = orb_decompose(comm, x[mine], np.ones(mine.sum()), LO, HI)
    local = migrate(comm, tree, {"positions": x[mine]})
    assert load_imbalance(comm, len(local["positions"])) <= 1.01


@pytest.mark.mpi
@pytest.mark.parametrize("layout", ["random", "all_on_rank0", "last_rank_empty"])
def test_migration_keeps_every_particle_once_and_on_its_owner(layout):
    # given a decomposition and particles held by the wrong ranks
    comm = world()
    x, w, ids = global_set("uniform")
    tree = orb_decompose(None, x, w, LO, HI, nranks=comm.size)
    mine = share(len(x), layout, comm.rank, comm.size)
    velocity = -x  # a second per-particle array, (n, 3)
    # when migrated
    out = migrate(comm, tree, {"positions": x[mine], "ids": ids[mine], "velocity": velocity[mine],
                               "mass": w[mine]})
    # then each particle lives on its owner, rows stay together, the local
    # order is by id and the global multiset of ids is unchanged
    assert np.all(tree.owner(out["positions"]) == comm.rank)
    assert np.array_equal(out["positions"], x[out["ids"]])
    assert np.array_equal(out["velocity"], velocity[out["ids"]])
    assert np.array_equal(out["mass"], w[out["ids"]])
    assert np.all(np.diff(out["ids"]) > 0)
    assert out["ids"].dtype == np.int64
    assert np.array_equal(np.sort(gathered(comm, out["ids"])), ids)


def expected_ghosts(tree, x, ids, rank, cutoff, periods):
    """Serial selection on the global set: images near this rank's box,
    less this rank's own particles unshifted."""
    idx, shift = ghost_candidates(x, tree.boxes[rank, 0], tree.boxes[rank, 1], cutoff, periods,
                                  exclude_inside=False)
    own = (tree.owner(x)[idx] == rank) & np.all(shift == 0.0, axis=1)
    return sorted_records(ids[idx[~own]], x[idx[~own]] + shift[~own])


@pytest.mark.mpi
@pytest.mark.parametrize("periods", [None, [1.0, 1.0, 1.0], [0.0, 1.0, 0.0]])
@pytest.mark.parametrize("layout", ["balanced", "one_rank_holds_all", "single_particle", "none"])
def test_ghost_exchange_matches_serial_selection(layout, periods):
    # given particles migrated to their owners, in layouts where ranks are
    # balanced, where rank 0 holds everything, or where most ranks are empty
    comm = world()
    x, w, ids = global_set("uniform", n=3_000)
    tree = orb_decompose(None, x, w, LO, HI, nranks=comm.size)
    if layout == "one_rank_holds_all":
        box = tree.boxes[0]
        x = box[0] + (box[1] - box[0]) * np.random.default_rng(23).random((3_000, 3))
    elif layout == "single_particle":
        x, ids = x[:1], ids[:1]
    elif layout == "none":
        x, ids = x[:0], ids[:0]
    mine = share(len(x), "random", comm.rank, comm.size)
    local = migrate(comm, tree, {"positions": x[mine], "ids": ids[mine]})
    # when the ghosts are planned and exchanged
    cutoff = 0.08
    plan = ghost_exchange_plan(comm, tree, local["positions"], cutoff, periods)
    ghosts = exchange_arrays(comm, plan, {"positions": local["positions"], "ids": local["ids"],
                                          "velocity": -local["positions"]})
    # then this rank receives exactly the serial selection for its box
    got_ids, got_x = sorted_records(ghosts["ids"], ghosts["positions"])
    want_ids, want_x = expected_ghosts(tree, x, ids, comm.rank, cutoff, periods)
    assert np.array_equal(got_ids, want_ids)
    assert np.array_equal(got_x, want_x)
    assert plan.n_recv == len(want_ids)
    # and unshifted arrays arrive unshifted, row for row
    assert np.array_equal(ghosts["velocity"], -x[ghosts["ids"]])
    if layout == "one_rank_holds_all":
        assert len(local["ids"]) == (len(x) if comm.rank == 0 else 0)


@pytest.mark.mpi
def test_load_imbalance_is_max_over_mean():
    comm = world()
    expected = comm.size / ((comm.size + 1) / 2.0)
    assert load_imbalance(comm, comm.rank + 1.0) == pytest.approx(expected, rel=1e-15)
