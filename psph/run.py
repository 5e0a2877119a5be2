"""Run or resume a scene: output directory, handlers, the step loop, the summary.

This is the Python API behind ``psph run`` and ``psph resume``::

    from psph.scene import load_scene
    from psph.run import run_scene, resume_run
    summary = run_scene(load_scene("jobs/sod_a.toml"), "runs/sod_a", steps=20)
    summary = resume_run("runs/sod_a", steps=40)   # ends where a straight 40-step run ends

Three handlers are asked "are you due?" after each step: the statistics
monitor, the snapshot writer and the checkpoint writer.  SIGTERM and SIGUSR1
(a batch system's "your wall time is nearly up") set a flag; after the step
in progress, a checkpoint is written and the run returns with
``RunSummary.interrupted`` set (``psph`` then exits with status 0).

A step that raises a SimulationError, or leaves a NaN or an inf in the state
(:mod:`psph.guards`), ends the run with a checkpoint of the state the step
started from, when every rank can take part in writing it (docs/stability.md).
"""
from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from psph.guards import (DivergenceGuard, InjectedFailure, every_rank_arrives,
                         failure_wait_seconds, non_finite_state, unreachable_end)
from psph.density_check import FILENAME as DENSITY_FILE, initial_density_check, not_checked_line
from psph.io.checkpoint import (CheckpointError, CheckpointWriter, StateCopy, list_checkpoints,
                                newest_valid_checkpoint, read_checkpoint)
from psph.io.errors import WriteFailed
from psph.io.output import SnapshotWriter
from psph.io.progress import Progress
from psph.io.statistics import StatisticsMonitor
from psph.particles import ParticleStore
from psph.scene import SceneError
from psph.simulation import Simulation, SimulationError

#: signals that ask for a checkpoint and a clean exit
STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1)


class NothingToDo(Exception):
    """``psph resume`` of a run that is already where it was asked to stop."""


class OutputError(OSError):
    """The output directory cannot be used; the message says why and what to do."""


@dataclass
class RunSummary:
    out_dir: str
    steps: int
    time: float
    wall_seconds: float
    snapshots: list = field(default_factory=list)
    energy_error: float = 0.0
    momentum_error: float = 0.0
    n: int = 0
    checkpoint: str = ""
    interrupted: str = ""     # the signal's name when a signal stopped the run
    start_step: int = 0
    #: the scene's physical units and their code values (binary scenes), one or more lines
    units: str = ""
    #: open boundaries: "injected N, accreted N, ejected N, merged N"
    boundaries: str = ""
    #: the initial density check (psph.density_check), as in density_check.txt
    density: str = ""

    def text(self) -> str:
        done = self.steps - self.start_step
        rate = done / self.wall_seconds if self.wall_seconds > 0 else 0.0
        head = (f"psph: stopped by {self.interrupted} at step {self.steps}, t = {self.time:.6g}; "
                f"resume with: psph resume {self.out_dir}" if self.interrupted else
                f"psph: done -- {self.steps} steps to t = {self.time:.6g}")
        return (f"{head}\n  {done} steps in {self.wall_seconds:.1f} s ({rate:.0f} steps/s), "
                f"{self.n} particles\n"
                f"  energy error {self.energy_error:.3e}, "
                + (f"momentum error = {self.momentum_error:.3e}\n" if math.isfinite(
                    self.momentum_error) else "momentum not conserved (external forces)\n")
                + (f"  {self.boundaries}\n" if self.boundaries else "")
                + (f"  {self.density}\n" if self.density else "")
                + (f"{self.units}\n" if self.units else "")
                + f"  output: {self.out_dir} ({len(self.snapshots)} snapshots, statistics.csv, "
                f"scene.toml, {DENSITY_FILE}, checkpoints/)")


def prepare_output_dir(out_dir: str, overwrite: bool = False) -> None:
    """Create the output directory; refuse to mix with or silently replace an earlier run."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output directory {out_dir!r}: {exc.strerror}; "
                          "choose another with --out DIR") from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise OutputError(f"output directory {out_dir!r} is not writable; "
                          "choose another with --out DIR")
    old = sorted(f for f in os.listdir(out_dir) if f.startswith("snapshot_") and f.endswith(".h5"))
    ck = os.path.join(out_dir, "checkpoints")
    if not old and os.path.isdir(ck) and os.listdir(ck):
        old = ["checkpoints/"]
    if old and not overwrite:
        raise OutputError(f"output directory {out_dir!r} already holds a run ({old[0]} ...); "
                          f"continue it with `psph resume {out_dir}`, pass --overwrite to "
                          "replace it, or choose another with --out DIR")
    if overwrite:
        for f in [f for f in old if f != "checkpoints/"] + ["statistics.csv"]:
            p = os.path.join(out_dir, f)
            if os.path.exists(p):
                os.remove(p)
        if os.path.isdir(ck):
            for f in os.listdir(ck):
                os.remove(os.path.join(ck, f))


class _StopRequest:
    """Signal handlers that only set a flag; restored when the run ends."""

    def __init__(self):
        self.signum = 0
        self._old = {}

    def __enter__(self):
        for s in STOP_SIGNALS:
            try:
                self._old[s] = signal.signal(s, self._handle)
            except ValueError:  # not the main thread: no handlers, no signals
                continue
            # a signal caught by the CLI while it was still starting up (imports, setup)
            self.signum = self.signum or getattr(self._old[s], "signum", 0)
        return self

    def _handle(self, signum, frame):
        self.signum = signum

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


def run_scene(scene, out_dir: str, steps: int | None = None, end_time: float | None = None,
              progress: bool | float = True, overwrite: bool = False, domain=None,
              stream=None) -> RunSummary:
    """Run a scene to its end time (or ``end_time``), or until the step counter reaches ``steps``.

    ``progress`` as for :func:`resume_run`."""
    rank = getattr(domain, "rank", 0)
    if rank == 0:
        prepare_output_dir(out_dir, overwrite)
        with open(os.path.join(out_dir, "scene.toml"), "w") as f:
            f.write(f"# resolved scene ({scene.source})\n" + scene.to_toml())
    _barrier(domain)
    t_end = scene.scene.end_time if end_time is None else float(end_time)
    sim = Simulation(scene, domain=domain)
    _check_reachable(sim, t_end, steps)
    density = _check_initial_density(sim, out_dir, rank, stream or sys.stderr)
    snaps = SnapshotWriter(out_dir, scene.scene.snapshot_interval, sim.time)
    stats = StatisticsMonitor(os.path.join(out_dir, "statistics.csv"),
                              scene.scene.statistics_every, rank)
    ckpt = CheckpointWriter.for_scene(scene, out_dir, rank)
    _mark_finished(out_dir, rank, None)
    with _full_disk(out_dir, ckpt):
        snaps.write(sim)
        stats.record(sim)
        summary = _advance(sim, out_dir, t_end, steps, snaps, stats, ckpt, progress, stream)
    summary.density = density
    return summary


@contextlib.contextmanager
def _full_disk(out_dir, ckpt):
    """A writer's :class:`psph.io.errors.WriteFailed` as one line that says how to go on.

    The writer has removed its temporary file and left the earlier files as
    they were; this adds the checkpoint a resume continues from.
    """
    try:
        yield
    except WriteFailed as exc:
        done = [p for p in list_checkpoints(ckpt.dir) if os.path.exists(p + ".sha256")]
        how = (f"free space (or move the run directory), then continue from {done[-1]} with "
               f"`psph resume {out_dir}`" if done else
               "no checkpoint was written yet: free space, then start again with "
               "`psph run ... --overwrite`")
        err = OutputError(f"{exc.strerror}; the earlier files are intact: {how}")
        err.on_every_rank = getattr(exc, "on_every_rank", False)
        raise err from None


def _check_initial_density(sim, out_dir, rank, stream) -> str:
    """Compare the first summation density with the setup's (every rank takes part);
    rank 0 warns when it is more than 5 % off and keeps the line in density_check.txt."""
    check = initial_density_check(sim)
    line = not_checked_line(sim.scene) if check is None else check.line()
    if rank == 0:
        if check is not None and check.off:
            print(check.warning(), file=stream)
        with open(os.path.join(out_dir, DENSITY_FILE), "w") as f:
            f.write(line + "\n")
    return line


def resume_run(target: str, steps: int | None = None, end_time: float | None = None,
               progress: bool | float = True, out_dir: str | None = None, comm=None,
               stream=None, overrides=()) -> RunSummary:
    """Continue a run from a checkpoint, bit for bit, on this communicator's rank count.

    Parameters
    ----------
    target : str
        A run directory (its newest valid checkpoint under ``checkpoints/`` is
        used) or a checkpoint file.
    steps : int, optional
        Stop when the step counter reaches this (as for :func:`run_scene`).
    end_time : float, optional
        Default: the end time of the run that wrote the checkpoint.
    progress : bool or float
        Rank 0's progress line: True (redrawn on a terminal, a line every 10 s
        otherwise), False (none), or the seconds between lines off a terminal.
    out_dir : str, optional
        Where output continues; default the run directory the checkpoint is in.
    comm : mpi4py communicator, optional
        More than one rank: each rank reads a slab and the MPI domain
        decomposes the particles afresh.
    overrides : iterable of str
        ``section.key=value`` changes of the output cadences
        (:data:`psph.scene.RESUME_KEYS`); the physics cannot change.  A new
        snapshot interval counts from the checkpoint's time, and because the
        steps land on output times the run is then no longer bitwise the
        straight one.
    """
    stream = stream or sys.stderr
    size = 1 if comm is None else comm.Get_size()
    rank = 0 if comm is None else comm.Get_rank()
    path = err = None
    if rank == 0:
        try:
            if os.path.isdir(target):
                path = newest_valid_checkpoint(
                    target, warn=lambda m: print(f"psph: warning: {m}", file=stream))
            else:
                from psph.io.checkpoint import verify_checkpoint
                verify_checkpoint(target)
                path = target
        except CheckpointError as exc:
            err = str(exc)
    if size > 1:
        path, err = comm.bcast((path, err), root=0)
    if err:
        exc = CheckpointError(err)
        exc.on_every_rank = True  # rank 0's verdict, broadcast: the CLI prints it once
        raise exc
    head = read_checkpoint(path, verify=False, particles=False)
    t_stop = head.end_time if end_time is None else float(end_time)
    if head.time >= t_stop * (1 - 1e-12) or (steps is not None and head.step >= steps):
        raise NothingToDo(
            f"nothing to do: {path} is at step {head.step}, t = {head.time:.6g}, already at "
            + (f"the run's end time {t_stop:.6g}" if head.time >= t_stop * (1 - 1e-12) else
               f"--steps {steps}") + "; give a later --end-time T or a larger --steps N to go "
            "further")
    if out_dir is None:
        d = os.path.dirname(os.path.abspath(path))
        out_dir = os.path.dirname(d) if os.path.basename(d) == "checkpoints" else d
    scene, changes = head.scene(), []
    if overrides:
        from psph.scene import resume_overrides
        scene, changes = resume_overrides(head.scene_text, overrides, f"{path} [scene]")
    if size > 1:
        from psph.decomposition.domain import MPIDomain
        periodic = [a in scene.boundaries.periodic for a in ("x", "y", "z")]
        domain = MPIDomain(comm, head.box_lo, head.box_hi, periodic, scene.dim,
                           scene.parallel.rebalance_threshold)
        n = head.n_total
        rows = slice(n * rank // size, n * (rank + 1) // size)
    else:
        domain, rows = None, None
    ck = read_checkpoint(path, verify=False, rows=rows)
    arrays = ck.arrays
    if size == 1 and ck.nranks > 1:
        # written by several ranks (rows in rank order): the order a 1-rank run keeps
        by_id = np.argsort(arrays["ids"], kind="stable")
        arrays = {k: v[by_id] for k, v in arrays.items()}
    store = ParticleStore.from_arrays(arrays, tuple(arrays))
    sim = Simulation(scene, domain=domain, store=store, time=ck.time, step=ck.step, dt=ck.dt,
                     box=(ck.box_lo, ck.box_hi), wall_impulse=ck.wall_impulse, restored=True)
    sim.counters = dict(ck.counters)
    t_end = ck.end_time if end_time is None else float(end_time)
    _check_reachable(sim, t_end, steps)
    snaps = SnapshotWriter(out_dir, scene.scene.snapshot_interval, sim.time)
    snaps.restore(ck.handlers.get("snapshots", {"index": 0, "next_time": sim.time}))
    if sim.synchronised and snaps.due(sim) and sim.time < t_end * (1 - 1e-12) and \
            (steps is None or ck.step < steps):
        # the run stopped at its end time, on an output time: its last snapshot is the
        # one a longer run writes here, so going further starts with the next one
        snaps.index += 1
        snaps.next_time = snaps._after(sim.time)
    if snaps.interval != float(head.scene().scene.snapshot_interval) and not snaps.due(sim):
        # a new cadence (resume --set) counts from now (a snapshot still due now is
        # written first)
        snaps.next_time = snaps._after(sim.time)
    stats = StatisticsMonitor(os.path.join(out_dir, "statistics.csv"),
                              scene.scene.statistics_every, rank, append=True)
    stats.restore(ck.handlers.get("statistics", {}), step=ck.step)
    ckpt = CheckpointWriter.for_scene(scene, out_dir, rank)
    ckpt.last_step = ck.step
    _mark_finished(out_dir, rank, None)
    if rank == 0:
        print(f"psph: resuming {scene.name!r} from {path} (step {ck.step}, t = {ck.time:.6g}, "
              f"{ck.n_total} particles, written on {ck.nranks} rank(s)) on {size} rank(s)",
              file=stream)
        for line in changes:
            print(f"psph: resume changes {line}", file=stream)
    with _full_disk(out_dir, ckpt):
        summary = _advance(sim, out_dir, t_end, steps, snaps, stats, ckpt, progress, stream)
    density = os.path.join(out_dir, DENSITY_FILE)
    if os.path.isfile(density):
        # the check of the run's start; a resumed run has no start of its own
        with open(density) as f:
            summary.density = f.readline().strip()
    return summary


#: written to the run directory when a run reaches its end (batch scripts stop resubmitting)
FINISHED = "finished"


def _mark_finished(out_dir, rank, sim):
    """Write ``out_dir/finished`` (step and time) at the end; remove it when (re)starting."""
    if rank != 0:
        return
    p = os.path.join(out_dir, FINISHED)
    if sim is None:
        if os.path.exists(p):
            os.remove(p)
    else:
        with open(p, "w") as f:
            f.write(f"step {sim.step_count} time {sim.time!r}\n")


def _check_reachable(sim, t_end, steps):
    """Refuse, before the first snapshot, a run whose end no allocation reaches (the same on every rank)."""
    msg = unreachable_end(sim, t_end, steps)
    if msg:
        raise SceneError(f"{sim.scene.source}: {msg}")


def _barrier(domain):
    if domain is not None and getattr(domain, "comm", None) is not None:
        domain.comm.Barrier()


def _advance(sim, out_dir, t_end, steps, snaps, stats, ckpt, progress, stream) -> RunSummary:
    """The step loop shared by a new and a resumed run."""
    stream = stream or sys.stderr
    rank = getattr(sim.domain, "rank", 0)
    handlers = {"statistics": stats, "snapshots": snaps}
    # progress: True (a line every 10 s off a terminal), False, or the seconds between lines
    every = 10.0 if progress is True else float(progress or 0.0)
    bar = Progress(t_end, sim.time, steps, enabled=bool(progress) and rank == 0, stream=stream,
                   every_s=every)
    wall0 = time.perf_counter()
    start_step = sim.step_count
    row = stats.rows[-1] if stats.rows else None
    interrupted = ""
    # tests: rank 0 signals itself at this step, as a batch system's pre-timeout signal would
    test_stop = int(os.environ.get("PSPH_TEST_SIGNAL_AT_STEP", "-1"))
    fail = InjectedFailure.from_env(rank)
    fail.install(sim)
    comm = getattr(sim.domain, "comm", None)
    # ranks agree on a failure over a communicator of their own (docs/stability.md)
    fail_comm = comm.Dup() if comm is not None and comm.Get_size() > 1 else None
    guard = DivergenceGuard.for_sim(sim)
    bad = non_finite_state(sim, rank)
    # global maxima in one reduction (each negated into a minimum): the NaN flag and the
    # divergence guard's references of the state the run starts from
    start = -sim.domain.min_each(-np.concatenate(([float(bool(bad))], guard.local(sim))))
    if start[0] > 0:
        err = _agreed_error(fail_comm, bad)
        err.args = (f"the state the run starts from is not finite: {err}",)
        raise err
    guard.remember(start[1:])
    step_seconds = 0.0
    with _StopRequest() as stop:
        while sim.time < t_end * (1 - 1e-12) and (steps is None or sim.step_count < steps):
            limit = min(t_end, snaps.time_limit()) - sim.time
            good = StateCopy(sim, handlers)  # the checkpoint if this step fails
            t0 = time.perf_counter()
            try:
                sim.step(limit)
            except SimulationError as exc:
                _stop_after_failure(str(exc), good, ckpt, t_end, out_dir, fail_comm,
                                    failure_wait_seconds(step_seconds), everyone_here=False)
            step_seconds = time.perf_counter() - t0
            if sim.step_count == test_stop and rank == 0:
                os.kill(os.getpid(), signal.SIGUSR1)
            fail.after_step(sim)
            bad = non_finite_state(sim, rank)
            # one reduction (global maxima, negated into a minimum): did any rank get a
            # signal, is any rank's wall clock due, does any rank hold a NaN or an inf (the
            # time-step minimum would drop it), and the divergence guard's maxima
            flags = -sim.domain.min_each(-np.concatenate((
                [float(stop.signum > 0), float(ckpt.hours_due()), float(bool(bad))],
                guard.local(sim))))
            if flags[2] > 0:
                _stop_after_failure(bad, good, ckpt, t_end, out_dir, fail_comm, 0.0,
                                    everyone_here=True)
            runaway = guard.runaway(flags[3:])
            if runaway:
                _stop_after_failure(guard.diagnose(sim, runaway), good, ckpt, t_end, out_dir,
                                    fail_comm, 0.0, everyone_here=True)
            guard.remember(flags[3:])
            if stats.due(sim):
                row = stats.record(sim)
                if guard.energy_runaway(row):  # the row is global: every rank agrees
                    _stop_after_failure(guard.diagnose(sim, "energy_error", row), good, ckpt,
                                        t_end, out_dir, fail_comm, 0.0, everyone_here=True)
            if sim.synchronised and snaps.due(sim) and sim.time < t_end * (1 - 1e-12):
                _write_snapshot(snaps, sim, fail)
            if flags[0] > 0 or flags[1] > 0 or ckpt.due(sim):
                ckpt.write(sim, handlers, t_end)
            if flags[0] > 0:
                interrupted = signal.Signals(stop.signum).name if stop.signum else "a signal"
                break
            bar.update(sim.time, sim.step_count, _bar_text(row))
        if not interrupted:
            # the state before the run's last outputs: a resume that goes further
            # writes them (the last snapshot's index, the last line) the same way
            ckpt.write(sim, handlers, t_end)
            if sim.synchronised:
                # (block steps stopped by --steps inside a cycle: no state to report)
                if stats.last_step != sim.step_count:
                    row = stats.record(sim)
                _write_snapshot(snaps, sim, fail)
            _mark_finished(out_dir, rank, sim)
    if fail_comm is not None:
        fail_comm.Free()
    if row is None:  # interrupted before the first line of a resumed run
        row = {"energy_error": float("nan"), "momentum_error": float("nan"), "n": sim.store.n,
               "energy_error_rate": float("nan")}
    bar.update(sim.time, sim.step_count, _bar_text(row), force=True)
    bar.close()
    from psph.units import describe_units

    c = sim.counters
    opened = ", ".join(f"{k} {int(c[k + '_count'])}" for k in
                       ("injected", "accreted", "ejected", "merged") if k + "_count" in c)
    momentum = float("nan") if sim.term("gravity") is not None else row["momentum_error"]
    return RunSummary(out_dir, sim.step_count, sim.time, time.perf_counter() - wall0,
                      list(snaps.paths), row["energy_error"], momentum, row["n"],
                      ckpt.paths[-1] if ckpt.paths else "", interrupted, start_step,
                      describe_units(sim.scene), opened)


def _write_snapshot(snaps, sim, fail):
    fail.before_snapshot(sim, os.path.join(snaps.out_dir, f"snapshot_{snaps.index:04d}.h5"))
    return snaps.write(sim)


def _agreed_error(fail_comm, message):
    """The SimulationError every rank raises: the first failing rank's message.

    Only called where every rank takes part (after a reduction, or once
    :func:`psph.guards.every_rank_arrives` said so).
    """
    if fail_comm is None:
        return SimulationError(message)
    found = [(r, m) for r, m in enumerate(fail_comm.allgather(message)) if m]
    r, text = found[0]
    if len({m for _, m in found}) > 1:
        text = f"rank {r}: {text} (and {len(found) - 1} other rank(s) failed too)"
    exc = SimulationError(text)
    exc.on_every_rank = True  # the same text on every rank: the CLI prints it once
    return exc


def _stop_after_failure(message, good, ckpt, t_end, out_dir, fail_comm, wait_s, everyone_here):
    """Checkpoint the state the failed step started from (``good``), then raise.

    ``everyone_here``: every rank called this (a failure found after the
    step's reduction).  Otherwise, under MPI, the ranks first agree that every
    rank failed in this step; when some rank is still inside the step no
    collective write is possible, and this rank raises its own error alone
    (the CLI then aborts every rank).
    """
    if fail_comm is not None and not everyone_here and not every_rank_arrives(fail_comm, wait_s):
        newest = list_checkpoints(ckpt.dir)
        raise SimulationError(
            f"{message}; the other ranks are still inside the step, so no checkpoint of the "
            "state before it can be written; the newest checkpoint is "
            f"{newest[-1] if newest else 'none'}") from None
    err = _agreed_error(fail_comm, message)
    if fail_comm is not None:
        # the checkpoint's collective calls go over fail_comm: some rank may have left the
        # step with a call on the domain's communicator that the others never made
        good.domain = SimpleNamespace(comm=fail_comm)
    try:
        path = ckpt.write(good, good.handlers, t_end)
    except Exception as exc:  # noqa: BLE001 -- the original error must still be told
        raise SimulationError(f"{err}; writing a checkpoint of the state before the step "
                              f"failed too: {exc}") from None
    err.args = (f"{err}; the last good state (step {good.step_count}, t = {good.time:.6g}) "
                f"is in {path}: fix the cause, then continue with `psph resume {out_dir}`",)
    raise err from None


def _bar_text(row) -> str:
    """The progress line's tail: particles, open-boundary rates (per unit time), energy error."""
    if row is None:
        return ""
    text = f"N {row['n']} | dE/E {row['energy_error']:.1e} | EEPR {row['energy_error_rate']:.1e}"
    if row.get("injected_count", 0) and row["time"] > 0:
        t = row["time"]
        text += (f" | in {row['injected_count'] / t:.0f} acc {row['accreted_count'] / t:.0f}"
                 f" ej {row['ejected_count'] / t:.0f} /t | bound {row['bound']}")
    return text
