"""Parallel snapshot writers: one HDF5 file written by every rank (docs/architecture.md section 5).

Rank r's particles (in its local, id-sorted order) fill the rows
``[offset_r, offset_r + n_r)`` of every ``/PartType0`` dataset, offsets in rank
order.  Two writers give the same file contents:

* ``"mpio"``: collective writes with h5py's ``mpio`` driver (needs h5py built
  with MPI, ``h5py.get_config().mpi``);
* ``"turns"``: rank 0 creates the file (header, full-size datasets, its own
  slab); then each rank in turn opens it, writes its slab and passes a token.

``write_snapshot_parallel(..., method="auto")`` picks ``"mpio"`` when h5py has
MPI support.  Either way the file is written under a temporary name and
renamed by rank 0 once every rank is done.  :func:`psph.io.snapshot.read_snapshot`
sorts by id, so readers see the same particles whatever the rank count.
"""
from __future__ import annotations

import os

import h5py
import numpy as np

from psph.io.snapshot import create_datasets, write_header

METHODS = ("auto", "mpio", "turns")


def has_mpio() -> bool:
    """Whether this h5py was built with MPI (the ``mpio`` driver)."""
    return bool(h5py.get_config().mpi)


def write_snapshot_parallel(comm, path, arrays: dict, method: str = "auto", **header) -> str:
    """Write this rank's rows of a snapshot into one shared file (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    path : str
        Final file name (the same on every rank).
    arrays : dict of dataset name -> ndarray
        This rank's rows (as from :func:`psph.io.snapshot.snapshot_arrays`);
        the same names, dtypes and row shapes on every rank, possibly 0 rows.
    method : {"auto", "mpio", "turns"}, default "auto"
    **header
        ``time``, ``step``, ``dimension``, ``box_size``, ``scene_text`` as for
        :func:`psph.io.snapshot.write_header`.

    Returns
    -------
    str
        The method used.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "auto":
        method = "mpio" if has_mpio() else "turns"
    if method == "mpio" and not has_mpio():
        raise RuntimeError("h5py has no MPI support (h5py.get_config().mpi is False); "
                           "use method='turns' or build h5py with HDF5_MPI=ON")
    rank, size = comm.Get_rank(), comm.Get_size()
    n_local = len(arrays["ParticleIDs"])
    counts = np.empty(size, dtype=np.int64)
    comm.Allgather(np.array([n_local], dtype=np.int64), counts)
    offset = int(counts[:rank].sum())
    n_total = int(counts.sum())
    dtypes = {k: (v.dtype, v.shape[1] if v.ndim > 1 else 1) for k, v in arrays.items()}
    tmp = f"{path}.tmp-mpi"
    needed = n_total * sum(v.itemsize * (v.shape[1] if v.ndim > 1 else 1)
                           for v in arrays.values())
    from psph.io.errors import check_space

    check_space(comm, path, needed)  # every rank refuses a write that cannot fit, together
    f = None
    try:  # on a failure half-way: no temporary file left, one line
        if method == "mpio":
            f = h5py.File(tmp, "w", driver="mpio", comm=comm)
            write_header(f, n_total=n_total, **header)
            dsets = create_datasets(f, n_total, dtypes)
            # same order on every rank: collective calls pair up; no particle anywhere (a
            # disc that fills from L1 at t = 0): empty datasets, no write (HDF5 refuses
            # a collective write into a dataset of no storage)
            for name in sorted(arrays) if n_total else ():
                _write_collective(dsets[name], arrays[name], offset)
            f.close()
        else:
            token = np.zeros(1, dtype=np.int64)
            if rank > 0:
                comm.Recv(token, source=rank - 1, tag=77)
            f = h5py.File(tmp, "w" if rank == 0 else "r+")
            if rank == 0:
                write_header(f, n_total=n_total, **header)
                dsets = create_datasets(f, n_total, dtypes)
            else:
                dsets = f["PartType0"]
            for name in sorted(arrays):
                if n_local:
                    dsets[name][offset:offset + n_local] = arrays[name]
            f.close()
            if rank + 1 < size:
                comm.Send(token, dest=rank + 1, tag=77)
    except (OSError, RuntimeError) as exc:
        raise failed_collective_write(f, tmp, path, exc, needed, method) from None
    comm.Barrier()
    if rank == 0:
        os.replace(tmp, path)
    comm.Barrier()
    return method


#: files whose collective write failed, kept open until the job ends (see below)
_ABANDONED = []


def failed_collective_write(f, tmp, path, exc, needed, method):
    """The error of a rank whose part of a shared-file write failed (a full disk).

    The temporary file is removed by this rank (the others may be waiting in a
    collective call of the write and never get there).  An ``mpio`` file is not
    closed: its close is collective while the ranks whose part succeeded are in
    another call, so it would hang, and HDF5 would flush it again (the flush is
    what failed).  It stays open until ``psph`` ends every rank (MPI_Abort, which
    it does on any error under MPI).  A ``turns`` file is this rank's own: it is
    closed without a second flush.  The error is marked as the same on every
    rank, so that rank 0 prints it when it failed too, and this rank after the
    CLI's grace time otherwise: one line either way.
    """
    from psph.io.errors import close_quietly, remove_quietly, write_failed

    if f is not None and method == "mpio":
        _ABANDONED.append(f)
    else:
        close_quietly(f)
    remove_quietly(tmp)
    err = write_failed(path, exc, needed)
    err.on_every_rank = True
    return err


def _write_collective(ds, a, offset):
    """Every rank takes part in the write, an empty rank with an empty selection."""
    from h5py import h5fd, h5p, h5s

    a = np.ascontiguousarray(a, dtype=ds.dtype)
    n = a.shape[0]
    row = ds.shape[1:]
    fspace = ds.id.get_space()
    if n:
        fspace.select_hyperslab((offset,) + (0,) * len(row), (n,) + row)
        mspace = h5s.create_simple(a.shape)
        buf = a
    else:
        fspace.select_none()
        mspace = h5s.create_simple((1,) + row)
        mspace.select_none()
        buf = np.zeros((1,) + row, dtype=ds.dtype)
    dxpl = h5p.create(h5p.DATASET_XFER)
    dxpl.set_dxpl_mpio(h5fd.MPIO_COLLECTIVE)
    ds.id.write(mspace, fspace, buf, dxpl=dxpl)
