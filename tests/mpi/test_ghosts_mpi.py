"""Ghosts of particles outside the domain box (MPI).

Given particles spread over a square and a cloud of gas that flew past its
top and sides (outside the ORB domain, owned by the box each clamps onto),
when the ghost exchange runs on the ranks, then every particle of another
rank within the cutoff of one of this rank's particles is among its ghosts
(the brute-force pair set over the whole cloud).
Before the ghosts were chosen by the distance to the closed rank boxes, two
such particles on either side of a cut, above the box, missed each other
(the free-edge box on 2 ranks lost its bits and then its internal energy).

Run: mpirun -n 2 .venv/bin/python -m pytest --with-mpi tests/mpi/test_ghosts_mpi.py
"""
import numpy as np
import pytest

from psph.decomposition import exchange_arrays, ghost_exchange_plan
from psph.decomposition.orb import orb_decompose

CUTOFF = 0.2


@pytest.mark.mpi(min_size=2)
def test_ghosts_of_particles_outside_the_domain_are_complete():
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rng = np.random.default_rng(7)
    inside = rng.uniform(0.0, 1.0, (400, 2))
    # gas above the top (y up to 1.6) and beyond both sides, across every cut
    outside = np.column_stack((rng.uniform(-0.5, 1.5, 300), rng.uniform(1.0, 1.6, 300)))
    everything = np.vstack((inside, outside))
    ids = np.arange(len(everything))
    tree = orb_decompose(None, inside, np.ones(len(inside)), [0.0, 0.0], [1.0, 1.0],
                         nranks=comm.Get_size())
    owner = tree.owner(everything)
    mine = owner == comm.Get_rank()
    plan = ghost_exchange_plan(comm, tree, everything[mine], CUTOFF)
    got = exchange_arrays(comm, plan, {"positions": everything[mine], "ids": ids[mine]})
    ghost_ids = set(got["ids"].tolist())
    d = everything[mine][:, None, :] - everything[None, :, :]
    close = (np.einsum("ijk,ijk->ij", d, d) < CUTOFF * CUTOFF).any(axis=0)
    needed = set(ids[close & ~mine].tolist())
    assert needed - ghost_ids == set()
    # on some rank, needed ghosts lie outside the domain box (the case at stake)
    outside_needed = sum(1 for i in needed if everything[i, 1] > 1.0)
    assert comm.allreduce(outside_needed) > 0
