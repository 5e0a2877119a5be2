"""Checkpoints under MPI (any rank count >= 1), in-process.

Run: mpirun -n 2 .venv/bin/python -m pytest --with-mpi tests/mpi/test_checkpoint_mpi.py

Given N/2 steps, a checkpoint and a resume to N on P ranks, then every
particle (matched by id) has the bits of a straight serial N-step run; the
collective (mpio) and the fallback (turns) writers give the same checkpoint.
"""
import os

import h5py
import numpy as np
import pytest

from psph.io.checkpoint import list_checkpoints, read_checkpoint, write_checkpoint
from psph.run import resume_run, run_scene
from psph.scene import load_scene

# a small periodic 2D gas shared by the checkpoint tests
with open(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenes", "lattice2d.toml")) as _f:
    LATTICE = _f.read()


def world():
    from mpi4py import MPI

    return MPI.COMM_WORLD


@pytest.fixture
def shared_dir(tmp_path):
    comm = world()
    d = comm.bcast(str(tmp_path), root=0)
    return d


def scene_file(d):
    comm = world()
    p = os.path.join(d, "lattice.toml")
    if comm.rank == 0:
        with open(p, "w") as f:
            f.write(LATTICE)
    comm.Barrier()
    return load_scene(p)


def by_id(ck):
    o = np.argsort(ck.arrays["ids"], kind="stable")
    return {k: v[o].tobytes() for k, v in ck.arrays.items()}


def final(run_dir):
    return read_checkpoint(list_checkpoints(os.path.join(run_dir, "checkpoints"))[-1])


@pytest.mark.mpi
def test_split_run_on_p_ranks_equals_a_straight_serial_run(shared_dir):
    from psph.decomposition.domain import MPIDomain

    comm = world()
    sc = scene_file(shared_dir)
    serial = os.path.join(shared_dir, f"serial{comm.rank}")  # every rank its own serial run
    run_scene(sc, serial, steps=30, progress=False)
    split = os.path.join(shared_dir, "split")
    run_scene(sc, split, steps=15, progress=False, domain=MPIDomain.for_scene(sc, comm))
    assert final(split).nranks == comm.size
    resume_run(split, steps=30, progress=False, comm=comm)
    a, b = final(serial), final(split)
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt)
    assert by_id(a) == by_id(b)


@pytest.mark.mpi
def test_collective_and_fallback_writers_give_the_same_checkpoint(shared_dir):
    from psph.decomposition.domain import MPIDomain
    from psph.simulation import Simulation

    comm = world()
    if not h5py.get_config().mpi:
        pytest.skip("h5py without MPI: only the fallback writer exists")
    sc = scene_file(shared_dir)
    sim = Simulation(sc, domain=MPIDomain.for_scene(sc, comm))
    sim.step()
    paths = [os.path.join(shared_dir, f"{m}.h5") for m in ("mpio", "turns")]
    for p, m in zip(paths, ("mpio", "turns")):
        write_checkpoint(p, sim, method=m)
    a, b = (read_checkpoint(p) for p in paths)
    assert {k: v.tobytes() for k, v in a.arrays.items()} == \
        {k: v.tobytes() for k, v in b.arrays.items()}
    assert a.n_total == 144 and a.nranks == comm.size
