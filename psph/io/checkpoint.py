"""Checkpoints: the full state of a run, to continue it bit for bit on any rank count.

docs/architecture.md section 5.  One HDF5 file per checkpoint::

    /Particles/<field>   every particle-store field over all particles (global
                         datasets; rows in rank order, each rank's rows in its
                         store order, so a 1-rank run reads back its own order)
    /State               attrs: time, step, dt, wall_impulse, box_lo, box_hi,
                         end_time, n_total, nranks
    /Counters            attrs: the simulation's open-system counters
    /Handlers/<name>     attrs: each output handler's state (statistics monitor:
                         e0 and its last line; snapshots: next index, next time)
    /Parameters          attr scene_toml: the resolved scene
    /Units, /Header      the scene's units as in a snapshot (psph.io.snapshot.write_units)
    /Code                attrs: psph_version, format

Never lose a checkpoint: the file is written under ``<name>.tmp``, flushed to
disk (fsync), renamed to ``<name>``, and only then is the SHA-256 of its bytes
written to ``<name>.sha256`` (``sha256sum -c`` format, itself written under a
temporary name and renamed).  A checkpoint without its ``.sha256`` (a write
that did not finish) or whose bytes do not match it is refused, with a message
that names the file and the reason; older checkpoints are only deleted after a
newer one is complete, so the newest *valid* one always exists.
"""
from __future__ import annotations

import glob
import hashlib
import os
import re
import time as _time
import tomllib
from dataclasses import dataclass, field

import h5py
import numpy as np

from psph import __version__

FORMAT = "psph-checkpoint-1"
_NAME = re.compile(r"checkpoint_(\d+)\.h5$")


class CheckpointError(Exception):
    """A checkpoint that cannot be used; the message names the file and the reason."""


@dataclass
class Checkpoint:
    """A checkpoint read back: the clock, the handlers' state, and (optionally) the particles."""

    path: str
    time: float
    step: int
    dt: float
    wall_impulse: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    end_time: float
    n_total: int
    nranks: int
    scene_text: str
    version: str
    counters: dict = field(default_factory=dict)
    handlers: dict = field(default_factory=dict)
    arrays: dict | None = None

    def scene(self):
        """The resolved scene of the run (a :class:`psph.scene.Scene`)."""
        from psph.scene import resolve, stored_scene

        return resolve(stored_scene(self.scene_text), f"{self.path} [scene]")


def checkpoint_name(step: int) -> str:
    return f"checkpoint_{int(step):010d}.h5"


class _HandlerState:
    def __init__(self, d: dict):
        self._d = d

    def state(self) -> dict:
        return self._d


class StateCopy:
    """A copy of everything a checkpoint holds, taken between two steps.

    :func:`write_checkpoint` and :meth:`CheckpointWriter.write` take it in
    place of the simulation: the step loop keeps one from the start of each
    step, so that a step that fails can still be checkpointed from the state
    it started in (docs/stability.md).  Costs one copy of the owned rows of
    every particle field per step (about 30 ns per particle).

    Parameters
    ----------
    sim : psph.simulation.Simulation
    handlers : dict, optional
        name -> object with ``state()``; their states are copied too.
    """

    def __init__(self, sim, handlers: dict | None = None):
        s = sim.store
        self.arrays = {k: s.active(k).copy() for k in s.field_names}
        self.scene = sim.scene
        self.domain = sim.domain
        self.dim = sim.dim
        self.time, self.step_count, self.dt = sim.time, sim.step_count, sim.dt
        self.wall_impulse = np.array(sim.wall_impulse, dtype=float)
        self.box_lo = np.array(sim.box_lo, dtype=float)
        self.box_hi = np.array(sim.box_hi, dtype=float)
        # counters hold scalars (and at most small arrays): no deepcopy per step
        self.counters = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                         for k, v in getattr(sim, "counters", {}).items()}
        self.handlers = {k: _HandlerState({a: np.array(v) if isinstance(v, np.ndarray) else v
                                           for a, v in h.state().items()})
                         for k, h in (handlers or {}).items()}

    @property
    def store(self):
        """The copied particles as a store (built when a checkpoint is written)."""
        from psph.particles import ParticleStore

        return ParticleStore.from_arrays(self.arrays, tuple(self.arrays))


# -- writing ---------------------------------------------------------------
def _comm_of(domain):
    comm = getattr(domain, "comm", None)
    if comm is None or comm.Get_size() == 1:
        return None
    return comm


def _test_pause(what: str) -> None:
    """Fault injection for the tests: ``PSPH_TEST_PAUSE="<what>:<k>:<marker>"`` makes the
    k-th such write create ``marker`` and sleep, so a test can SIGKILL it mid-write."""
    spec = os.environ.get("PSPH_TEST_PAUSE")
    if not spec:
        return
    kind, k, marker = spec.split(":", 2)
    if kind != what:
        return
    _test_pause.count = getattr(_test_pause, "count", 0) + 1
    if _test_pause.count == int(k):
        with open(marker, "w") as f:
            f.write(str(os.getpid()))
        _time.sleep(120)


def _fsync_path(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def file_sha256(path: str, block: int = 1 << 22) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(block)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def _write_attrs(grp, d: dict) -> None:
    for k, v in d.items():
        if v is None:
            continue
        grp.attrs[k] = np.asarray(v) if not isinstance(v, str) else v


def _write_meta(f, sim, n_total, nranks, end_time, handlers) -> None:
    st = f.create_group("State")
    _write_attrs(st, {
        "time": np.float64(sim.time), "step": np.int64(sim.step_count),
        "dt": np.float64(sim.dt), "wall_impulse": np.asarray(sim.wall_impulse, dtype=np.float64),
        "box_lo": np.asarray(sim.box_lo, dtype=np.float64),
        "box_hi": np.asarray(sim.box_hi, dtype=np.float64),
        "end_time": np.float64(end_time), "n_total": np.int64(n_total),
        "nranks": np.int64(nranks)})
    _write_attrs(f.create_group("Counters"), getattr(sim, "counters", {}))
    hg = f.create_group("Handlers")
    for name, h in (handlers or {}).items():
        _write_attrs(hg.create_group(name), h.state())
    f.create_group("Parameters").attrs["scene_toml"] = sim.scene.to_toml()
    from psph.io.snapshot import write_units
    from psph.units import snapshot_units

    write_units(f, snapshot_units(sim.scene))  # /Units, /Header UnitSystem: as in the snapshots
    code = f.create_group("Code")
    code.attrs["psph_version"] = __version__
    code.attrs["format"] = FORMAT


def write_checkpoint(path: str, sim, handlers: dict | None = None, end_time=None,
                     method: str = "auto") -> str:
    """Write ``sim``'s full state to ``path`` (collective under MPI); returns ``path``.

    Parameters
    ----------
    path : str
        Final name; the file is written as ``path + ".tmp"`` and renamed.
    sim : psph.simulation.Simulation
    handlers : dict, optional
        name -> object with ``state() -> dict`` (scalars or arrays).
    end_time : float, optional
        The run's end time (default: the scene's).
    method : {"auto", "mpio", "turns"}, default "auto"
        Under MPI: collective writes with h5py's ``mpio`` driver ("auto" when
        h5py has MPI support), or ranks writing their rows in turn (the fallback).
    """
    comm = _comm_of(sim.domain)
    rank = 0 if comm is None else comm.Get_rank()
    nranks = 1 if comm is None else comm.Get_size()
    store = sim.store
    names = sorted(store.field_names)  # the same order on every rank
    counts = [store.n] if comm is None else comm.allgather(store.n)
    n_total = int(sum(counts))
    offset = int(sum(counts[:rank]))
    end_time = sim.scene.scene.end_time if end_time is None else float(end_time)
    tmp = path + ".tmp"

    def create(f):
        _write_meta(f, sim, n_total, nranks, end_time, handlers)
        grp = f.create_group("Particles")
        for name in names:
            a = store.active(name)
            grp.create_dataset(name, shape=(n_total,) + a.shape[1:], dtype=a.dtype)

    def fill(f):
        for name in names:
            a = store.active(name)
            if a.shape[0]:
                f["Particles"][name][offset:offset + a.shape[0]] = a

    if method == "auto":
        method = "mpio" if h5py.get_config().mpi else "turns"
    from psph.io.errors import check_space, hdf5_image, remove_quietly, write_failed, \
        write_file_bytes

    needed = n_total * sum(store.active(k).itemsize * int(np.prod(store.active(k).shape[1:]))
                           for k in names)
    if comm is None:
        # made in memory, then written: a full disk is one WriteFailed, no temporary file
        def build(f):
            create(f)
            if os.environ.get("PSPH_TEST_PAUSE"):  # tests: a half-written file on disk
                f.flush()
                with open(tmp, "wb") as part:
                    part.write(f.id.get_file_image())
            _test_pause("checkpoint")
            fill(f)

        write_file_bytes(tmp, hdf5_image(build), path)
    else:
        check_space(comm, path, needed)
    f = None
    try:  # a shared file: on a failure half-way no temporary file is left, one line
        if comm is None:
            pass
        elif method == "mpio":
            from psph.io.parallel import _write_collective

            f = h5py.File(tmp, "w", driver="mpio", comm=comm)
            create(f)
            for name in names:  # the same order on every rank: the collective calls pair up
                _write_collective(f["Particles"][name], store.active(name), offset)
            f.close()
        else:
            # no parallel HDF5: rank 0 lays the file out, then ranks write their rows in turn
            if rank == 0:
                f = h5py.File(tmp, "w")
                create(f)
                f.close()
            for r in range(nranks):
                comm.Barrier()
                if r == rank:
                    f = h5py.File(tmp, "r+")
                    fill(f)
                    f.close()
            comm.Barrier()
    except (OSError, RuntimeError) as exc:
        from psph.io.parallel import failed_collective_write

        raise failed_collective_write(f, tmp, path, exc, needed, method) from None
    if rank == 0:
        side = path + ".sha256"
        try:
            _fsync_path(tmp)
            os.replace(tmp, path)
            _fsync_path(os.path.dirname(os.path.abspath(path)))
            digest = file_sha256(path)
            with open(side + ".tmp", "w") as f:
                f.write(f"{digest}  {os.path.basename(path)}\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(side + ".tmp", side)
            _fsync_path(os.path.dirname(os.path.abspath(path)))
        except OSError as exc:
            # without its checksum the new file is no checkpoint: remove it, keep the older
            for p in (tmp, side + ".tmp", path):
                remove_quietly(p)
            raise write_failed(path, exc, needed) from None
    if comm is not None:
        comm.Barrier()
    return path


# -- verifying and reading -------------------------------------------------
def verify_checkpoint(path: str) -> None:
    """Raise :class:`CheckpointError` unless ``path`` is complete and matches its checksum."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise CheckpointError(f"checkpoint {path!r} does not exist")
    side = path + ".sha256"
    if not os.path.isfile(side):
        raise CheckpointError(
            f"checkpoint {path!r} has no checksum file {os.path.basename(side)!r}: its write "
            "did not finish (or it was copied without it); use an older checkpoint")
    with open(side) as f:
        text = f.read().split()
    if not text or not re.fullmatch(r"[0-9a-f]{64}", text[0]):
        raise CheckpointError(f"checkpoint {path!r}: checksum file {side!r} is malformed")
    try:
        with h5py.File(path, "r") as f:
            if "State" not in f or "Particles" not in f:
                raise CheckpointError(f"checkpoint {path!r} is not a psph checkpoint "
                                      "(no /State or /Particles group)")
    except (OSError, RuntimeError, KeyError) as exc:  # RuntimeError: damaged metadata
        msg = str(exc)
        why = ("is truncated" if "truncated" in msg else "is not a readable HDF5 file"
               if isinstance(exc, OSError) else "is damaged")
        raise CheckpointError(f"checkpoint {path!r} {why} ({msg})") from None
    digest = file_sha256(path)
    if digest != text[0]:
        raise CheckpointError(
            f"checkpoint {path!r} fails its SHA-256 checksum (file {digest[:16]}..., "
            f"{os.path.basename(side)} says {text[0][:16]}...): it was damaged or altered "
            "after it was written; use an older checkpoint")


def _attrs(grp) -> dict:
    out = {}
    for k, v in grp.attrs.items():
        if isinstance(v, bytes):
            v = v.decode()
        elif isinstance(v, np.ndarray) and v.ndim == 0:
            v = v[()]
        if isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def read_checkpoint(path: str, verify: bool = True, particles: bool = True,
                    rows: slice | None = None) -> Checkpoint:
    """Read a checkpoint (verified first unless ``verify=False``).

    ``particles=False`` reads only the clock, scene and handler state;
    ``rows`` reads a slab of the global datasets.
    """
    path = os.fspath(path)
    if verify:
        verify_checkpoint(path)
    try:
        with h5py.File(path, "r") as f:
            st = _attrs(f["State"])
            scene_text = f["Parameters"].attrs["scene_toml"]
            if isinstance(scene_text, bytes):
                scene_text = scene_text.decode()
            arrays = None
            if particles:
                sl = slice(None) if rows is None else rows
                arrays = {k: ds[sl] for k, ds in f["Particles"].items()}
                _check_particles(path, arrays)
            return Checkpoint(
                path=path, time=float(st["time"]), step=int(st["step"]), dt=float(st["dt"]),
                wall_impulse=np.asarray(st["wall_impulse"], dtype=float),
                box_lo=np.asarray(st["box_lo"], dtype=float),
                box_hi=np.asarray(st["box_hi"], dtype=float),
                end_time=float(st["end_time"]), n_total=int(st["n_total"]),
                nranks=int(st["nranks"]), scene_text=scene_text,
                version=str(f["Code"].attrs.get("psph_version", "")),
                counters=_attrs(f["Counters"]),
                handlers={k: _attrs(g) for k, g in f["Handlers"].items()},
                arrays=arrays)
    except (KeyError, OSError, RuntimeError, ValueError, TypeError) as exc:
        # h5py's errors for missing or damaged objects, numpy's and tomllib's for damaged
        # attribute values (UnicodeDecodeError is a ValueError)
        raise CheckpointError(f"checkpoint {path!r} is incomplete or not a psph checkpoint "
                              f"({exc})") from None


def _check_particles(path, arrays: dict) -> None:
    """Masses and smoothing lengths of a run are positive: anything else is a damaged file
    (one whose checksum was written over damaged bytes, or another tool's).  A non-finite
    state is left to the run's own check of the state it starts from, which names the
    particle (psph.guards.non_finite_state)."""
    for key in ("mass", "smoothing_length"):
        a = arrays.get(key)
        if a is not None and a.size and not np.all(a > 0):  # also catches NaN
            raise CheckpointError(f"checkpoint {path!r}: /Particles/{key} holds "
                                  f"{a[~(a > 0)][0]:.6g}, not a positive number: the file is "
                                  "damaged; use an older checkpoint")


def list_checkpoints(directory: str) -> list:
    """Checkpoint files in ``directory``, oldest step first."""
    found = []
    for p in glob.glob(os.path.join(directory, "checkpoint_*.h5")):
        m = _NAME.search(os.path.basename(p))
        if m:
            found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found)]


def newest_valid_checkpoint(run_dir: str, warn=None) -> str:
    """The newest checkpoint under ``run_dir/checkpoints/`` that passes verification.

    Invalid newer ones are skipped (``warn(message)`` is told why); raises
    :class:`CheckpointError` when there is none.
    """
    d = os.path.join(run_dir, "checkpoints")
    if not os.path.isdir(d):
        raise CheckpointError(f"{run_dir!r} has no checkpoints/ directory: not a psph run "
                              "directory, or the run wrote no checkpoint")
    reasons = []
    for p in reversed(list_checkpoints(d)):
        try:
            verify_checkpoint(p)
            return p
        except CheckpointError as exc:
            reasons.append(str(exc))
            if warn:
                warn(f"skipping {exc}")
    raise CheckpointError(f"no valid checkpoint in {d!r}"
                          + (": " + "; ".join(reasons) if reasons else " (none written)"))


# -- the handler -----------------------------------------------------------
class CheckpointWriter:
    """Writes ``checkpoints/checkpoint_<step>.h5`` every N steps and every H wall-clock hours.

    Parameters
    ----------
    run_dir : str
    every_steps : int
        0: no step cadence.
    every_hours : float
        0: no wall-clock cadence.
    keep : int
        How many of the newest complete checkpoints stay; older ones are deleted
        once a newer one is complete.
    rank : int
        Rank 0 manages the directory.
    """

    def __init__(self, run_dir, every_steps=0, every_hours=0.0, keep=3, rank=0):
        self.dir = os.path.join(run_dir, "checkpoints")
        self.every_steps = int(every_steps)
        self.every_hours = float(every_hours)
        self.keep = int(keep)
        self.rank = rank
        self.last_step = None
        self.last_wall = _time.monotonic()
        self.paths = []
        if rank == 0:
            os.makedirs(self.dir, exist_ok=True)
            for p in glob.glob(os.path.join(self.dir, "*.tmp")):
                os.remove(p)  # left by a write that was killed; never valid

    @classmethod
    def for_scene(cls, scene, run_dir, rank=0):
        c = scene.checkpoint
        return cls(run_dir, c.every_steps, c.every_hours, c.keep, rank)

    def due(self, sim) -> bool:
        """Due by the step cadence (the same on every rank)."""
        return self.every_steps > 0 and sim.step_count % self.every_steps == 0

    def hours_due(self) -> bool:
        """Due by this rank's wall clock (the caller agrees on it across ranks)."""
        return (self.every_hours > 0
                and _time.monotonic() - self.last_wall >= self.every_hours * 3600.0)

    def write(self, sim, handlers=None, end_time=None) -> str:
        path = os.path.join(self.dir, checkpoint_name(sim.step_count))
        if self.last_step == sim.step_count:
            return path  # same step, same state: already written
        write_checkpoint(path, sim, handlers, end_time)
        self.last_step = sim.step_count
        self.last_wall = _time.monotonic()
        self.paths.append(path)
        if self.rank == 0:
            self._prune()
        return path

    def _prune(self):
        complete = [p for p in list_checkpoints(self.dir) if os.path.exists(p + ".sha256")]
        for p in complete[: max(len(complete) - self.keep, 0)]:
            for q in (p + ".sha256", p):
                if os.path.exists(q):
                    os.remove(q)
