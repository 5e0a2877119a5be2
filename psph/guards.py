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


def timestep_collapse(sim, dt: float, head: str = "", tail: str = "") -> str:
    """The diagnostic of a time step below ``[time] dt_min``: which particle, where, which criterion.

    Called by every rank after the global time-step minimum (the same ``dt``
    everywhere), so the ranks may gather the limiting particle's description
    and all raise the same message.  ``head`` replaces the opening (the time
    step and why it is refused), ``tail`` follows the fix.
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
    dt_min = not head
    head = head or (f"time step {dt:.3g} below [time] dt_min = {sim.physics.dt_min:g} after "
                    f"step {sim.step_count} (t = {sim.time:.6g})")
    if not name:
        return f"{head}: no particle limit explains it; check [time] dt_max{tail}"
    where = f" on rank {rank}" if rank else ""
    return (f"{head}: the {name} limit of particle id {pid} at {_fmt(np.array(pos))}{where} "
            f"({detail}) gives {value:.3g}; {COLLAPSE_FIX.get(name, 'check the scene')}"
            + (", or lower [time] dt_min" if dt_min else "") + tail)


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


def timestep_failure(sim, dt: float) -> str:
    """The diagnostic of a global time step that is zero, NaN or inf (``next_dt``).

    Infinite: nothing limits it (no sound speed, no force): ``[time] dt_max``
    is the fix.  Zero or NaN: a particle's limit underflowed or is not a number,
    which only a state that ran away gives (a runaway acceleration or signal
    speed); the particle and its criterion are named as for ``[time] dt_min``.
    Called by every rank after the global minimum (the same ``dt`` everywhere).
    """
    if dt == math.inf:
        return (f"time step {dt} at t = {sim.time}: nothing limits it (no sound speed and no "
                "force); set [time] dt_max")
    return timestep_collapse(sim, dt, head=(
        f"time step {dt:.3g} after step {sim.step_count} (t = {sim.time:.6g}): the state has "
        "run away (a time step that small is no physical flow)"), tail=(
        "; the divergence guard ([guard] growth, energy_error) stops such a run earlier "
        "unless it is off"))


# -- the divergence guard ----------------------------------------------------
#: the contribution -> what to change when it runs away
RUNAWAY_FIX = {
    "flebbe": "the Flebbe shear stress is unstable at close pairs with a singular kernel "
              "gradient: set physics.viscosity_form = 'direct', or a kernel with a bounded "
              "gradient (kernel.scheme = 'sph'), or lower physics.nu",
    "direct": "lower physics.nu (or alpha_ss), raise kernel.h or lower [time] viscous",
    "hydro": "lower [time] courant and force, raise artificial viscosity alpha or kernel.h, "
             "or check the initial conditions (a jump beyond the resolution)",
    "gravity": "raise [boundaries] accretion_radius, or set [time] orbital (e.g. 0.05) so "
               "that close orbits are resolved",
}

#: the contribution -> its name in the diagnostic
RUNAWAY_NAME = {"flebbe": "the physical viscosity (Flebbe stress, viscosity_form 'flebbe')",
                "direct": "the physical viscosity (viscosity_form 'direct')",
                "central": "the physical viscosity (viscosity_form 'central')",
                "hydro": "hydro (pressure and artificial viscosity)",
                "gravity": "gravity"}


class DivergenceGuard:
    """Stop a run whose state runs away, before it spends its allocation (``[guard]``).

    After every step the loop reduces, with the flags it already agrees on, four
    global numbers: the largest acceleration |a| of a moving particle, the
    largest specific energy u + v^2/2, the largest signal speed and the smallest
    h (:meth:`local`).  The run stops when

    * the largest |a| exceeds ``growth`` times its reference of any of the last
      ``window`` steps, the reference being max(|a|_max, v_sig,max^2 / h_min)
      then (so that a gas at rest, |a| ~ 0, is no reference), or
    * the largest u + v^2/2 exceeds ``growth`` times max(that, v_sig,max^2) of
      any of the last ``window`` steps, or
    * the monitor's energy error, at its cadence, exceeds ``energy_error`` in
      magnitude.

    A diverging run grows its accelerations by a factor of 10 per step (the
    GASPHER ring with the Flebbe stress); a physical flow changes them little
    within a step, since the time step follows them.  ``growth = 0`` and
    ``energy_error = 0`` turn the checks off.

    The diagnostic names the particle with the largest |a| (or u + v^2/2), its
    position, neighbour count and rank, and which contribution to its
    acceleration is the largest: gravity (the external terms, evaluated at
    its position), the physical viscosity (recorded in each force evaluation:
    :meth:`install`) or hydro (the rest: pressure and artificial viscosity).
    """

    def __init__(self, growth: float, window: int, energy_error: float):
        from collections import deque

        self.growth = float(growth)
        self.window = int(window)
        self.energy_error = float(energy_error)
        self.history = deque(maxlen=max(self.window, 1))
        self.viscous = None     # the viscous acceleration of the last force evaluation
        self.form = ""

    @classmethod
    def for_sim(cls, sim) -> "DivergenceGuard":
        g = sim.scene.guard
        guard = cls(g.growth, g.window, g.energy_error)
        guard.install(sim)
        return guard

    def install(self, sim) -> None:
        """Record the physical viscosity's acceleration in each force evaluation (store order).

        Costs two copies of the acceleration array per force evaluation, only in
        scenes with a physical viscosity, and only while the growth check is on.
        """
        visc = sim.term("viscosity")
        if visc is None or self.growth <= 0:
            return
        self.form = getattr(visc, "form", "")
        force = visc.force

        def recorded(store, ctx, ghosts, acc, du_dt):
            before = acc.copy()
            force(store, ctx, ghosts, acc, du_dt)
            self.viscous = acc - before

        visc.force = recorded

    # -- the per-step numbers --------------------------------------------------
    NUMBERS = 4

    def local(self, sim) -> np.ndarray:
        """This rank's [max |a|, max u + v^2/2, max v_sig, -min h] (owned, moving particles)."""
        s = sim.store
        if s.n == 0 or self.growth <= 0:
            return np.array([0.0, 0.0, 0.0, -math.inf])
        moving = ~s["fixed"]
        if not moving.any():
            return np.array([0.0, 0.0, 0.0, -math.inf])
        a2 = np.einsum("ij,ij->i", s["acceleration"], s["acceleration"])[moving]
        v = s["velocity"][moving]
        e = s["internal_energy"][moving] + 0.5 * np.einsum("ij,ij->i", v, v)
        return np.array([math.sqrt(float(a2.max())), float(e.max()),
                         float(s["signal_speed"][moving].max()),
                         -float(s["smoothing_length"][moving].min())])

    def remember(self, values) -> None:
        """Keep the step's references (the global values of :meth:`local`)."""
        amax, emax, vsig, neg_h = (float(x) for x in values)
        hmin = -neg_h
        floor = vsig * vsig
        a_floor = floor / hmin if math.isfinite(hmin) and hmin > 0 else 0.0
        self.history.append((max(amax, a_floor), max(emax, floor)))

    def runaway(self, values) -> str:
        """"acceleration" or "energy" when the global values grew past ``growth``, else ""."""
        if self.growth <= 0 or not self.history:
            return ""
        amax, emax = float(values[0]), float(values[1])
        a_ref = min(h[0] for h in self.history)
        e_ref = min(h[1] for h in self.history)
        if a_ref > 0 and amax > self.growth * a_ref:
            self.found = ("acceleration", amax, a_ref)
            return "acceleration"
        if e_ref > 0 and emax > self.growth * e_ref:
            self.found = ("energy", emax, e_ref)
            return "energy"
        return ""

    def energy_runaway(self, row) -> bool:
        err = row.get("energy_error", 0.0) if row else 0.0
        return self.energy_error > 0 and math.isfinite(err) and abs(err) > self.energy_error

    # -- the diagnostic ----------------------------------------------------------
    def diagnose(self, sim, what: str, row=None) -> str:
        """The one-line diagnostic; every rank calls it (it gathers the particle's description)."""
        s = sim.store
        rank = getattr(sim.domain, "rank", 0)
        by = "energy" if what != "acceleration" else "acceleration"
        best = (-math.inf, "", "", "hydro")
        if s.n and (~s["fixed"]).any():
            moving = np.flatnonzero(~s["fixed"])
            if by == "acceleration":
                key = np.einsum("ij,ij->i", s["acceleration"], s["acceleration"])[moving]
            else:
                v = s["velocity"][moving]
                key = s["internal_energy"][moving] + 0.5 * np.einsum("ij,ij->i", v, v)
            i = int(moving[int(np.argmax(key))])
            best = (float(key.max()),) + self._particle(sim, i, rank)
        comm = getattr(sim.domain, "comm", None)
        if comm is not None and comm.Get_size() > 1:
            best = max(comm.allgather(best), key=lambda b: b[0])
        _, where, parts, culprit = best
        if what == "acceleration":
            _, now, ref = self.found
            head = (f"divergence: the largest acceleration grew to {now:.3g}, {now / ref:.3g} "
                    f"times its value of the last {len(self.history)} step(s) ({ref:.3g}; more "
                    f"than [guard] growth = {self.growth:g})")
        elif what == "energy":
            _, now, ref = self.found
            head = (f"divergence: the largest specific energy u + v^2/2 grew to {now:.3g}, "
                    f"{now / ref:.3g} times its value of the last {len(self.history)} step(s) "
                    f"({ref:.3g}; more than [guard] growth = {self.growth:g})")
        else:
            head = (f"divergence: the energy error {row['energy_error']:.3g} exceeds [guard] "
                    f"energy_error = {self.energy_error:g}")
        return (f"{head} after step {sim.step_count} (t = {sim.time:.6g}) at {where}; {parts}: "
                f"{RUNAWAY_NAME.get(culprit, f'the physical viscosity ({culprit!r} form)')} "
                f"ran away; {RUNAWAY_FIX.get(culprit, RUNAWAY_FIX['direct'])}; if the growth is "
                "physical, raise [guard] growth or energy_error (0 turns a check off)")

    def _particle(self, sim, i: int, rank: int):
        """(where, contributions, culprit) of owned row ``i``."""
        s = sim.store
        a = np.array(s["acceleration"][i], dtype=float)
        gravity = np.zeros(3)
        for t in sim.terms:
            if "external" in getattr(t, "passes", ()):
                g = np.zeros((1, 3))
                t.external(sim, s["position"][i:i + 1].copy(), g)
                t.calls["external"] -= 1  # a diagnostic, not a pass of the step
                gravity += g[0]
        viscous = np.zeros(3)
        if self.viscous is not None and len(self.viscous) == s.n:
            viscous = self.viscous[i]
        parts = {"hydro": a - gravity - viscous, "gravity": gravity}
        if self.form:
            parts[self.form] = viscous
        mags = {k: float(np.linalg.norm(v)) for k, v in parts.items()}
        culprit = max(mags, key=mags.get)
        on = f" on rank {rank}" if rank else ""
        v = s["velocity"][i, : sim.dim]
        where = (f"particle id {int(s['ids'][i])} at {_fmt(s['position'][i, : sim.dim])}{on} "
                 f"(h = {s['smoothing_length'][i]:.3g}, {int(s['neighbours'][i])} neighbours, "
                 f"|v| = {float(np.linalg.norm(v)):.3g}, u = {s['internal_energy'][i]:.3g})")
        text = f"|a| = {float(np.linalg.norm(a)):.3g}, of which " + ", ".join(
            f"{k if k in ('hydro', 'gravity') else 'viscosity'} {mags[k]:.3g}" for k in mags
            if k != "gravity" or mags[k] > 0)
        return where, text, culprit
