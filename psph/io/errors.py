"""A write that fails (a full disk) is one error that names the file, the space and the fix.

Every writer of a run (snapshots, checkpoints, the statistics file) writes
under a temporary name and renames it when complete.  When the operating
system refuses the bytes -- ENOSPC, or HDF5's ``file write failed`` /
``Unable to flush`` wrapping it -- the writer closes what it opened without
letting HDF5 flush again (:func:`close_quietly`), removes its temporary file,
leaves every earlier file as it was, and raises :class:`WriteFailed`, whose
message is one line.  ``psph.run`` adds where the run can continue from and
``psph`` prints it (exit status 2; under MPI every rank ends: docs/stability.md).
"""
from __future__ import annotations

import errno
import os


class WriteFailed(OSError):
    """A file of the run could not be written; the message is one line and says why."""


def _free_bytes(path: str) -> int | None:
    d = os.path.dirname(os.path.abspath(path))
    try:
        st = os.statvfs(d)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _mb(n: float) -> str:
    return f"{n / 1e6:.3g} MB" if n >= 1e5 else f"{n / 1e3:.3g} kB"


def is_full_disk(exc: BaseException) -> bool:
    """ENOSPC (or EDQUOT), also when HDF5 wraps it in its own error text."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    text = str(exc)
    return "No space left on device" in text or "errno = 28" in text or \
        "Disk quota exceeded" in text


def write_failed(path: str, exc: BaseException, needed: float | None = None) -> WriteFailed:
    """The :class:`WriteFailed` for ``path``: the reason, the space needed and free, one line."""
    if is_full_disk(exc):
        free = _free_bytes(path)
        space = (f" (needs about {_mb(needed)}" if needed else " (") + (
            f"{'; ' if needed else ''}{_mb(free)} free there)" if free is not None else ")")
        why = "no space left on the device" + (space if space != " ()" else "")
        err = WriteFailed(errno.ENOSPC, f"cannot write {path}: {why}")
    else:
        first = " ".join(str(exc).split())  # h5py's messages span lines
        err = WriteFailed(getattr(exc, "errno", None) or errno.EIO,
                          f"cannot write {path}: {first[:300]}")
    err.path = path
    err.full_disk = is_full_disk(exc)
    return err


def close_quietly(f) -> None:
    """Close an h5py file after a failed write, never raising, at most once per file.

    A failed ``close()`` (its flush failed) leaves HDF5's file open with its
    dirty cache; the library would flush it again at exit, on a full disk, and
    has crashed there.  So the file is closed with every object in it, and
    when that fails too the low-level id is closed (no flush is attempted on
    an id whose flush has failed: HDF5 then drops the cache).
    """
    if f is None:
        return
    try:
        f.close()
        return
    except Exception:  # noqa: BLE001 -- the write already failed; the caller reports it
        pass
    try:
        fid = getattr(f, "id", None)
        if fid is not None and fid.valid:
            fid.close()
    except Exception:  # noqa: BLE001
        pass


def remove_quietly(path: str) -> None:
    """Remove a temporary file if it is there; never raise."""
    try:
        os.remove(path)
    except OSError:
        pass


def write_file_bytes(tmp: str, data, path: str) -> None:
    """Write ``data`` to ``tmp``, flushed to disk; on a failure remove ``tmp`` and raise
    :class:`WriteFailed` for ``path`` (the file the bytes were meant for)."""
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        remove_quietly(tmp)
        raise write_failed(path, exc, len(data)) from None


def hdf5_image(build) -> memoryview:
    """The bytes of an HDF5 file that ``build(f)`` fills, made in memory.

    The serial writers build their files here and write the bytes themselves
    (:func:`write_file_bytes`): HDF5 never meets a full disk, so no dataset or
    file of it is left half-flushed (on a real full disk the flush of a file
    HDF5 had written to directly failed again when its objects were freed,
    and the process died with a segmentation fault).  Costs one copy of the
    file in memory while it is written.
    """
    import io

    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        build(f)
    return buf.getbuffer()


#: room asked for beyond the datasets' bytes, for HDF5's own metadata (headers,
#: attributes: 21 kB on a 2500-particle checkpoint of 384 kB of data) and a margin
METADATA_ROOM = 1 << 18


def check_space(comm, path: str, needed: float) -> None:
    """Refuse a shared-file write (collective) when its directory lacks the room for it.

    Every rank calls it; rank 0 looks at the free space and tells the others, so
    that on a full disk every rank raises the same :class:`WriteFailed` before
    HDF5 opens the file (a collective HDF5 write that fails half-way cannot be
    closed cleanly: :func:`psph.io.parallel.failed_collective_write`).
    """
    free = _free_bytes(path) if comm.Get_rank() == 0 else None
    free = comm.bcast(free, root=0)
    needed = 1.1 * needed + METADATA_ROOM
    if free is not None and free < needed:
        err = write_failed(path, OSError(errno.ENOSPC, "No space left on device"), needed)
        err.on_every_rank = True
        raise err
