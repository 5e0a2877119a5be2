"""MPI tests of the MPI domain: the particle state equals the serial run bit for bit.

Run: mpirun -n 2 .venv/bin/python -m pytest --with-mpi tests/mpi/test_domain_mpi.py
(any rank count works; CI uses 2). Every rank also runs the serial reference
on the whole set, so each rank's particles can be checked against it by id.
"""
import os

import h5py
import numpy as np
import pytest

from psph.scene import load_scene
from psph.simulation import Simulation

JOBS = os.path.join(os.path.dirname(__file__), "..", "..", "jobs")
STATE = ("position", "velocity", "density", "internal_energy", "pressure", "acceleration")


def world():
    from mpi4py import MPI

    return MPI.COMM_WORLD


def tube(kernel="gasper", n_x=24, **extra):
    """A small 3D Sod tube (2 400 particles) from jobs/sod_3d.toml."""
    sets = [f"kernel.type={kernel}", f"setup.n_x={n_x}", "setup.x_max=0.22857142857142856",
            "setup.x_interface=0.11428571428571428", "setup.n_wall=4"]
    sets += [f"{k}={v}" for k, v in extra.items()]
    return load_scene(os.path.join(JOBS, "sod_3d.toml"), overrides=sets)


def run(scene, steps, domain=None):
    sim = Simulation(scene, domain=domain)
    for _ in range(steps):
        sim.step()
    return sim


def assert_matches_serial(sim, ref):
    """This rank's particles equal the serial run's rows with the same ids, bit for bit."""
    s, r = sim.store, ref.store
    rows = np.searchsorted(r["ids"], s["ids"])
    assert np.array_equal(r["ids"][rows], s["ids"])
    for name in STATE:
        assert np.array_equal(s[name], r[name][rows]), name
    total = world().allreduce(s.n)
    assert total == r.n
    assert sim.time == ref.time and sim.dt == ref.dt


@pytest.mark.mpi
@pytest.mark.parametrize("kernel", ["gasper", "cubic"])
def test_tube_is_bitwise_equal_to_the_serial_run(kernel):
    # given the 3D tube on all ranks and, on each rank, the serial run
    from psph.decomposition.domain import MPIDomain

    comm = world()
    scene = tube(kernel)
    ref = run(scene, 6)
    # when stepped with the MPI domain
    sim = run(scene, 6, MPIDomain.for_scene(scene, comm))
    # then every particle's state, matched by id, is bitwise the serial one
    assert_matches_serial(sim, ref)


@pytest.mark.mpi
def test_neighbour_cap_is_bitwise_equal_to_the_serial_run():
    # given the 3D tube with GASPHER summing over its 40 nearest neighbours (R_j of the
    # ghosts comes from their owners), when stepped on the ranks, then bitwise the serial run
    from psph.decomposition.domain import MPIDomain

    scene = tube("gasper", **{"kernel.neighbour_cap": 40})
    ref = run(scene, 6)
    assert_matches_serial(run(scene, 6, MPIDomain.for_scene(scene, world())), ref)


@pytest.mark.mpi
def test_shepard_self_term_is_bitwise_equal_to_the_serial_run():
    # given the 3D tube with GASPHER's Shepard self term (the neighbours' cubic volumes
    # come with one more ghost exchange), when stepped on the ranks, then bitwise serial
    from psph.decomposition.domain import MPIDomain

    from psph.scene import resolve

    scene = resolve({"scene": {"name": "box", "dimension": 3, "end_time": 1.0},
                     "kernel": {"type": "gasper", "h": 0.1, "cutoff": 4.0,
                                "self_term": "shepard"},
                     "boundaries": {"periodic": ["x", "y", "z"]},
                     "setup": {"kind": "lattice", "n_per_axis": 12, "jitter": 0.3,
                               "velocity": [0.3, -0.2, 0.1]}})
    ref = run(scene, 4)
    assert_matches_serial(run(scene, 4, MPIDomain.for_scene(scene, world())), ref)


@pytest.mark.mpi
@pytest.mark.parametrize("kernel", ["gasper", "cubic"])
def test_fast_mode_matches_the_serial_run_to_round_off(kernel):
    # given the 3D tube in the fast mode (each pair once; a pair across a cut is
    # evaluated on both ranks, each keeping its own particle's half)
    from psph.decomposition.domain import MPIDomain

    scene = tube(kernel, **{"parallel.reproducibility": "fast"})
    ref = run(scene, 6)
    sim = run(scene, 6, MPIDomain.for_scene(scene, world()))
    # then after 6 steps every particle's state, matched by id, equals the serial run's
    # to 1e-12 of the field's largest value (not bitwise: the sums run in another order)
    s, r = sim.store, ref.store
    rows = np.searchsorted(r["ids"], s["ids"])
    assert np.array_equal(r["ids"][rows], s["ids"])
    assert world().allreduce(s.n) == r.n
    for name in STATE:
        x, y = s[name], r[name][rows]
        assert np.max(np.abs(x - y), initial=0.0) <= 1e-12 * np.max(np.abs(r[name])), name


@pytest.mark.mpi
@pytest.mark.parametrize("layout", ["root", "single"])
def test_all_on_rank0_and_empty_ranks_run(layout):
    # given every particle starting on rank 0 ("root": the first ORB moves them;
    # "single": rank 0 keeps everything, the other ranks stay empty)
    from psph.decomposition.domain import MPIDomain

    comm = world()
    scene = tube()
    ref = run(scene, 3)
    domain = MPIDomain.for_scene(scene, comm, layout=layout)
    sim = run(scene, 3, domain)
    # then the run goes through and equals the serial one
    assert_matches_serial(sim, ref)
    counts = comm.allgather(sim.store.n)
    if layout == "single":
        assert counts[0] == ref.store.n and sum(counts[1:]) == 0
    elif comm.size > 1:
        assert max(counts) < ref.store.n


@pytest.mark.mpi
def test_rebalancing_every_step_keeps_the_state():
    # given a threshold so low that every step rebalances on the measured cost
    from psph.decomposition.domain import MPIDomain

    comm = world()
    # (GASPHER as printed: its fast waves change the neighbour counts within 4 steps; with
    # the volume self term, the 3D tube's default at l = 3, the two halves' costs stay
    # equal to the last bit over them and nothing rebalances)
    scene = tube(**{"parallel.rebalance_threshold": 1.0000000001,
                    "kernel.self_term": "exclude"})
    ref = run(scene, 4)
    domain = MPIDomain.for_scene(scene, comm)
    sim = run(scene, 4, domain)
    assert_matches_serial(sim, ref)
    if comm.size > 1:
        assert domain.rebalances >= 1


@pytest.mark.mpi
def test_periodic_lattice_and_1d_tube_match_serial():
    # a fully periodic jittered box (images on every axis) and the 1D tube
    from psph.decomposition.domain import MPIDomain
    from psph.scene import resolve

    comm = world()
    box = resolve({"scene": {"name": "box", "dimension": 3, "end_time": 1.0},
                   "kernel": {"type": "gaussian", "h": 0.15, "cutoff": 3.0},
                   "boundaries": {"periodic": ["x", "y", "z"]},
                   "setup": {"kind": "lattice", "n_per_axis": 10, "jitter": 0.3,
                             "velocity": [0.3, -0.2, 0.1]}})
    sod = load_scene(os.path.join(JOBS, "sod_a.toml"), "quick")
    for scene in (box, sod):
        ref = run(scene, 4)
        sim = run(scene, 4, MPIDomain.for_scene(scene, comm))
        assert_matches_serial(sim, ref)


@pytest.mark.mpi
def test_collective_and_fallback_writers_give_identical_datasets(tmp_path_factory):
    # given one state written by the mpio writer and by the ranks-in-turn writer
    from psph.decomposition.domain import MPIDomain
    from psph.io.parallel import has_mpio, write_snapshot_parallel
    from psph.io.snapshot import read_snapshot, snapshot_arrays, write_snapshot_serial

    comm = world()
    scene = tube()
    domain = MPIDomain.for_scene(scene, comm)
    sim = run(scene, 2, domain)
    d = comm.bcast(str(tmp_path_factory.mktemp("snap")) if comm.rank == 0 else None)
    header = dict(time=sim.time, step=sim.step_count, dimension=3,
                  box_size=sim.box_hi - sim.box_lo, scene_text=scene.to_toml())
    arrays = snapshot_arrays(sim.store)
    methods = ["turns"] + (["mpio"] if has_mpio() else [])
    for m in methods:
        assert write_snapshot_parallel(comm, f"{d}/{m}.h5", arrays, method=m, **header) == m
    if comm.rank == 0:
        ref = run(scene, 2)
        write_snapshot_serial(f"{d}/serial.h5", snapshot_arrays(ref.store), **header)
    comm.Barrier()
    # then every dataset and attribute is identical, and sorted by id they equal
    # the serial file's
    if comm.rank == 0:
        files = [h5py.File(f"{d}/{m}.h5", "r") for m in methods]
        a = files[0]
        for f in files[1:]:
            assert set(a["PartType0"]) == set(f["PartType0"])
            for name in a["PartType0"]:
                assert np.array_equal(a["PartType0"][name][...], f["PartType0"][name][...])
            for g in ("Header", "Units", "Parameters"):
                for k, v in a[g].attrs.items():
                    assert np.array_equal(np.asarray(v), np.asarray(f[g].attrs[k])), (g, k)
        for f in files:
            f.close()
        par, ser = read_snapshot(f"{d}/turns.h5"), read_snapshot(f"{d}/serial.h5")
        for key in ser.fields:
            assert np.array_equal(par[key], ser[key]), key
    comm.Barrier()


@pytest.mark.mpi
@pytest.mark.parametrize("h", [0.2, 0.3])
def test_a_support_beyond_half_the_periodic_box_matches_serial(h):
    # a Gaussian support 3 h of 0.6 and 0.9 of the period: pairs meet through two
    # images, and the ranks' one-period ghost shifts still give the serial sum
    from psph.decomposition.domain import MPIDomain
    from psph.scene import resolve

    box = resolve({"scene": {"name": "box", "dimension": 2, "end_time": 1.0},
                   "kernel": {"type": "gaussian", "h": h, "cutoff": 3.0},
                   "boundaries": {"periodic": ["x", "y"]},
                   "setup": {"kind": "lattice", "n_per_axis": 12, "jitter": 0.3,
                             "velocity": [0.3, 0.1, 0.0]}})
    ref = run(box, 3)
    sim = run(box, 3, MPIDomain.for_scene(box, world()))
    assert_matches_serial(sim, ref)
