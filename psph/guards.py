"""Guards of the step loop: stop on a non-finite state, keep the last good state.

The step loop (:func:`psph.run._advance`) asks, after every step, whether any
owned particle's state holds a NaN or an inf (:func:`non_finite_state`); the
time-step minimum would silently drop a NaN (``min(dt, nan)`` is ``dt``), so
without this check a run steps on with a poisoned particle.  Before every step
it keeps a copy of the state (:class:`psph.io.checkpoint.StateCopy`), so that a
failure inside the step ends with a checkpoint of the state the step started
from.  docs/stability.md explains the design and its cost.

``PSPH_TEST_FAIL`` (tests only) injects a failure: :class:`InjectedFailure`.
"""
from __future__ import annotations

import errno
import math
import os
import time

import numpy as np

#: the fields checked after every step (accelerations and du/dt are those that
#: the next step's kick will use; the signal speed and a switch's alpha set the
#: next time step, whose minimum would drop a NaN)
CHECKED_FIELDS = ("position", "velocity", "internal_energy", "acceleration", "du_dt",
                  "density", "signal_speed", "av_alpha")


def non_finite_state(sim, rank: int = 0) -> str:
    """The diagnostic of the first non-finite value in ``sim``'s owned particles, or "".

    Names the field, the particle id, its position, how many particles are
    affected, the step and the time.  A sum over each field screens it (a NaN
    or an inf makes the sum non-finite); only a field that fails the screen is
    searched, so a healthy step costs one pass over the checked fields.
    """
    s = sim.store
    for name in CHECKED_FIELDS:
        if not s.has(name) or s.n == 0:
            continue
        a = s.active(name)
        with np.errstate(over="ignore", invalid="ignore"):
            screen = float(np.add.reduce(a, axis=None))
        if math.isfinite(screen):
            continue
        bad = ~np.isfinite(a)
        if bad.ndim > 1:
            bad = bad.any(axis=1)
        rows = np.flatnonzero(bad)
        if rows.size == 0:  # the sum overflowed; every value is finite
            continue
        i = int(rows[0])
        value = a[i] if a.ndim == 1 else a[i, : sim.dim]
        where = f" on rank {rank}" if rank else ""
        return (f"non-finite {name} {_fmt(value)} for particle id {int(s['ids'][i])} at "
                f"{_fmt(s['position'][i, : sim.dim])}{where} after step {sim.step_count} "
                f"(t = {sim.time:.6g}); {rows.size} particle(s) affected")
    return ""


def _fmt(v) -> str:
    v = np.atleast_1d(v)
    text = ", ".join(f"{x:.6g}" for x in v)
    return text if v.size == 1 else f"[{text}]"


#: a run whose end is more steps of its first time step away than this is refused
#: (a year at 30 000 steps/s; the time step of a real run grows by far less than
#: the factor that would bring it back within reach)
MAX_PROJECTED_STEPS = 1e12


def unreachable_end(sim, t_end: float, steps) -> str:
    """Why the run cannot reach ``t_end`` in any allocation (``end_time = 1e300``), or "".

    Only when no ``--steps`` limit is given: a step-limited run may name any
    end time.  ``sim.dt`` is global, so every rank returns the same text.
    """
    if steps is not None or not sim.dt > 0:
        return ""
    projected = (t_end - sim.time) / sim.dt
    if projected <= MAX_PROJECTED_STEPS:
        return ""
    return (f"end time {t_end:.6g} is {projected:.3g} steps of the first time step "
            f"{sim.dt:.3g} away (more than {MAX_PROJECTED_STEPS:.0e}): set [scene] end_time "
            "to the time you mean, or stop by step count with --steps N")


def failure_wait_seconds(last_step_seconds: float) -> float:
    """How long a rank that failed inside a step waits for the others (docs/stability.md).

    Ranks that fail in the same step arrive within a step's time of each
    other: they left the step between the same two collective calls.
    """
    return 5.0 + 2.0 * max(last_step_seconds, 0.0)


def every_rank_arrives(comm, wait_s: float) -> bool:
    """True when every rank of ``comm`` calls this within ``wait_s`` seconds of each other.

    A non-blocking barrier on a communicator used for nothing else: ranks
    still inside a collective call of the step never arrive, and the caller
    then knows it cannot write a collective checkpoint.
    """
    req = comm.Ibarrier()
    deadline = time.monotonic() + wait_s
    while not req.Test():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


class InjectedFailure:
    """``PSPH_TEST_FAIL="RANK:STEP:WHERE"``: fail on rank RANK (or ``all``) at step STEP.

    For the tests (tests/extremes/).  WHERE is ``density`` (a
    :class:`SimulationError` in the density pass of step STEP, where a particle
    without neighbours is reported), ``snapshot`` (an ENOSPC ``OSError`` in the
    first snapshot write at or after step STEP), ``nan:FIELD`` (FIELD of the
    rank's first particle becomes NaN after step STEP) or ``collapse`` (with block
    time steps: after the first step from STEP on that ends inside a cycle, every
    particle of the rank asks for a step of 1e-300, below the finest level the cycle
    can have).
    """

    def __init__(self, spec: str | None, rank: int):
        self.active = False
        if not spec:
            return
        r, step, self.where = spec.split(":", 2)
        self.step = int(step)
        self.active = r == "all" or int(r) == rank
        self.rank = rank

    @classmethod
    def from_env(cls, rank: int) -> "InjectedFailure":
        return cls(os.environ.get("PSPH_TEST_FAIL"), rank)

    def install(self, sim) -> None:
        """Arm the density-pass failure: it fires between the density sum and ghost update 2."""
        if not (self.active and self.where == "density"):
            return
        from psph.simulation import SimulationError

        update = sim.domain.ghost_update

        def failing_update(fields):
            if sim.step_count + 1 >= self.step:  # the step in progress
                raise SimulationError(f"PSPH_TEST_FAIL: injected failure in the density pass "
                                      f"of step {sim.step_count + 1} on rank {self.rank}")
            return update(fields)

        sim.domain.ghost_update = failing_update

    def before_snapshot(self, sim, path: str) -> None:
        if self.active and self.where == "snapshot" and sim.step_count >= self.step:
            raise OSError(errno.ENOSPC, "No space left on device (PSPH_TEST_FAIL)", path)

    def after_step(self, sim) -> None:
        if self.active and self.where == "collapse" and sim.step_count >= self.step \
                and not getattr(self, "fired", False) and sim.counters.get("block_tick", 0):
            sim.store["dt_limit"][:] = 1e-300
            self.fired = True
        if self.active and self.where.startswith("nan:") and sim.step_count == self.step \
                and sim.store.n:
            a = sim.store.active(self.where[4:])
            if a.ndim == 1:
                a[0] = np.nan
            else:
                a[0, 0] = np.nan


#: what to change when a criterion's time step collapses (``[time] dt_min``)
COLLAPSE_FIX = {
    "courant": "a signal speed this high is a shock or a pair of particles approaching at "
               "speed: check the initial conditions (a pressure or velocity jump beyond the "
               "resolution), raise kernel.h or artificial viscosity alpha",
    "force": "an acceleration this large is a close pair or a steep pressure gradient: "
             "raise kernel.h, turn on physics.merging, or check the initial conditions",
    "energy": "internal energy changes on this time scale: check the initial conditions, "
              "or set [time] energy = 0 (the limit is optional)",
    "viscous": "dt <= viscous h^2 / nu: lower the viscosity (physics.nu, alpha_ss) or raise "
               "kernel.h",
    "orbital": "a particle this close to a mass: raise [boundaries] accretion_radius",
}


def timestep_collapse(sim, dt: float) -> str:
    """The diagnostic of a time step below ``[time] dt_min``: which particle, where, which criterion.

    Called by every rank after the global time-step minimum (the same ``dt``
    everywhere), so the ranks may gather the limiting particle's description
    and all raise the same message.
    """
    s = sim.store
    best = (math.inf, "", -1, [], "")
    if s.n:
        limits = sim.timestep_limits()
        if "force" in limits:  # fixed (wall) particles do not limit the step by force
            limits["force"] = np.where(s["fixed"], np.inf, limits["force"])
        for name, values in limits.items():
            if values.size == 0:
                continue
            i = int(np.argmin(values))
            if values[i] < best[0]:
                best = (float(values[i]), name, int(s["ids"][i]),
                        [float(x) for x in s["position"][i, : sim.dim]], _particle_detail(
                            sim, name, i))
    comm = getattr(sim.domain, "comm", None)
    if comm is not None and comm.Get_size() > 1:
        found = comm.allgather(best + (comm.Get_rank(),))
        best = min(found, key=lambda b: (b[0], b[5]))
        rank = best[5]
    else:
        rank = 0
    value, name, pid, pos, detail = best[:5]
    head = (f"time step {dt:.3g} below [time] dt_min = {sim.physics.dt_min:g} after step "
            f"{sim.step_count} (t = {sim.time:.6g})")
    if not name:
        return f"{head}: no particle limit explains it; check [time] dt_max"
    where = f" on rank {rank}" if rank else ""
    return (f"{head}: the {name} limit of particle id {pid} at {_fmt(np.array(pos))}{where} "
            f"({detail}) gives {value:.3g}; {COLLAPSE_FIX.get(name, 'check the scene')}, or "
            "lower [time] dt_min")


def _particle_detail(sim, criterion: str, i: int) -> str:
    """The quantities behind one particle's limit, for the collapse diagnostic."""
    s = sim.store
    h = f"h = {s['smoothing_length'][i]:.3g}"
    if criterion == "courant":
        return f"{h}, signal speed {s['signal_speed'][i]:.3g}"
    if criterion == "force":
        return f"{h}, |a| = {float(np.linalg.norm(s['acceleration'][i])):.3g}"
    if criterion == "energy":
        return f"u = {s['internal_energy'][i]:.3g}, du/dt = {s['du_dt'][i]:.3g}"
    return h
