"""Individual (block) time steps on a power-of-two hierarchy (docs/timesteps.md).

A *cycle* of length Delta is cut into 2^K ticks (K = ``[time] block_levels`` at
the cycle's start).  A particle on level L takes steps of 2^(K-L) ticks,
Delta / 2^L; its step begins at ``tick_start`` and ends at ``tick_end``.  When
a particle needs a level finer than K inside a cycle, every tick count is
multiplied by the power of two that makes room (exact integer arithmetic, the
same on every rank), up to :data:`MAX_LEVELS`; only below that is it a
time-step collapse.  One call of
:func:`substep` advances the whole set from the current tick T to the next
tick T' at which any particle's step ends:

1. *open*: the particles whose step ended at T choose a level (their own limit
   C h / v_sig etc., ``dt_limit``; the limiter; the tick grid) and take the
   opening half kick  v_{1/2} = K(v, a, dt_i / 2),  u_{1/2} = u + (du/dt) dt_i / 2;
2. *drift* every particle by T' - T: x += v_{1/2} (T' - T);  wrap, migrate,
   boundary pass (new particles start a zero-length step at T');
3. *forces* for the *active* particles (step ending at T', and the neighbours
   woken below) with every particle predicted to T':
   v = K(v_{1/2}, a, T' - t_mid_i),  u = u_{1/2} + (du/dt)(T' - t_mid_i);
   inactive particles keep their density, forces and limits; their pressure is
   re-evaluated from the stale density and the predicted u;
4. *close* the active particles: v = K(v_{1/2}, a_new, dt_i / 2), same for u.

With every particle on one level this is the global kick-drift-kick.  At the
end of a cycle every particle is closed (synchronised): statistics,
snapshots and the energy monitor only read synchronised states.

The limiter (Saitoh & Makino 2009): at opening a particle's level is at least
its neighbours' finest level minus ``[time] block_limiter``, and a particle
whose neighbour has just opened on a level more than ``block_limiter`` finer
is *woken*: its step ends at the current T' instead of its planned end, its
opening kick shortened to the step it actually took (Durier & Dalla Vecchia
2012); its position, drifted with the longer kick's velocity, is not corrected.

Every decision is per particle, from fields that travel with it, and the
cycle length and T' are global reductions of exact values, so the results do
not depend on the rank count; the clock (tick, cycle start, Delta) is in the
simulation's counters and every per-particle field in the store, so a
checkpoint taken anywhere in a cycle resumes bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from psph.integrate import check_internal_energy, kick_velocity
from psph.neighbours import neighbours_within, walk_buffers

#: the finest level a cycle may be refined to (ticks stay below 2^62 in int64)
MAX_LEVELS = 52

#: per-particle fields of the hierarchy (psph.particles.FIELD_TYPES)
FIELDS = ("time_level", "tick_start", "tick_end", "dt_limit", "neighbour_level",
          "density_rate")


@njit(cache=True)
def wake_walk(sources, pos, level, owned, active, radius, limiter, cell_coord, cell_start,
              dims, offsets, out_wake):
    """Mark owned, inactive rows within ``radius`` of a source whose level exceeds theirs
    by more than ``limiter`` (sorted rows; ``out_wake`` is set, never cleared)."""
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    for s in range(sources.size):
        i = sources[s]
        m = neighbours_within(i, radius, pos, cell_coord, cell_start, dims, runs, cand_row,
                              cand_pos, rows, dist2, state)
        li = level[i]
        for k in range(m):
            j = rows[k]
            if owned[j] and not active[j] and level[j] < li - limiter:
                out_wake[j] = True


@njit(cache=True)
def finest_neighbour_level(targets, pos, level, radius, cell_coord, cell_start, dims, offsets):
    """max level over the rows within ``radius`` of each target (itself included)."""
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    out = np.empty(targets.size, dtype=np.int64)
    for t in range(targets.size):
        m = neighbours_within(targets[t], radius, pos, cell_coord, cell_start, dims, runs,
                              cand_row, cand_pos, rows, dist2, state)
        best = level[targets[t]]
        for k in range(m):
            if level[rows[k]] > best:
                best = level[rows[k]]
        out[t] = best
    return out


@njit(cache=True)
def neighbour_counts_of(targets, pos, radius, cell_coord, cell_start, dims, offsets):
    """How many other rows lie within ``radius`` of each target."""
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    out = np.empty(targets.size, dtype=np.int64)
    for t in range(targets.size):
        out[t] = neighbours_within(targets[t], radius, pos, cell_coord, cell_start, dims, runs,
                                   cand_row, cand_pos, rows, dist2, state) - 1
    return out


def levels_for(dt, delta: float, levels: int) -> np.ndarray:
    """The coarsest level L with delta / 2^L <= dt (0 where dt >= delta; levels + 1 where
    even the finest step is too long)."""
    dt = np.asarray(dt, dtype=float)
    with np.errstate(divide="ignore"):
        guess = np.ceil(np.log2(delta / dt))
    if not np.isfinite(guess).all():  # (nan_to_num costs as much as the rest)
        guess = np.nan_to_num(guess, nan=0.0, posinf=levels + 1, neginf=0.0)
    lev = np.clip(guess, 0, levels + 1).astype(np.int64)
    # exact powers of two settle the rounding of log2 either way
    too_long = np.ldexp(delta, -lev) > dt
    lev[too_long] += 1
    lower = (lev > 0) & (np.ldexp(delta, -(lev - 1)) <= dt)
    lev[lower] -= 1
    return np.minimum(lev, levels + 1)


def aligned_level(tick: int, levels: int) -> int:
    """The coarsest level whose steps may start at ``tick`` (tick a multiple of 2^(K-L))."""
    if tick == 0:
        return 0
    return levels - ((tick & -tick).bit_length() - 1)


class BlockClock:
    """The hierarchy's settings and its clock (kept in ``sim.counters``)."""

    def __init__(self, levels: int, limiter: int):
        #: the levels of a cycle at its start (it may be refined, :func:`refine`)
        self.levels = int(levels)
        self.limiter = int(limiter)

    @staticmethod
    def depth(sim) -> int:
        """K: the current cycle's levels (ticks per cycle 2^K)."""
        return int(sim.counters["block_levels"])

    @staticmethod
    def start(sim) -> None:
        c = sim.counters
        c.setdefault("block_tick", 0)
        c.setdefault("block_t0", float(sim.time))
        c.setdefault("block_delta", 0.0)
        c.setdefault("block_substeps", 0)
        c.setdefault("block_levels", sim.block.levels)

    @staticmethod
    def tick(sim) -> int:
        return int(sim.counters.get("block_tick", 0))

    def unit(self, sim) -> float:
        return math.ldexp(float(sim.counters["block_delta"]), -self.depth(sim))

    def predict_tau(self, sim) -> np.ndarray:
        """Each owned particle's time from its step's midpoint to now (code units)."""
        s = sim.store
        now = self.tick(sim)
        return (now - 0.5 * (s["tick_start"] + s["tick_end"])) * self.unit(sim)

    def at_step_end(self, sim) -> np.ndarray:
        """Owned particles whose step ends at the current tick."""
        return sim.store["tick_end"] == self.tick(sim)

    # -- inside a force evaluation ----------------------------------------
    def activate(self, sim, srt, grid, where, active, radius):
        """Wake the owned neighbours of the particles that opened this substep too coarse;
        returns the active mask (owned rows) with them added."""
        s = sim.store
        n_owned = s.n
        woken = self._lonely_with_company(s, srt, grid, where, active, radius)
        lev = srt["time_level"]
        opened = np.flatnonzero(srt["tick_start"] == int(sim.counters["block_opened_at"]))
        idle = s["time_level"][~active]
        if opened.size and idle.size and lev[opened].max() - self.limiter > idle.min():
            # (else no source is finer than any idle particle by more than allowed)
            opened = opened[lev[opened] - self.limiter > idle.min()]
            owned_s = np.ascontiguousarray(grid.order < n_owned)
            act_s = np.zeros(grid.order.size, dtype=bool)
            act_s[:n_owned] = active
            act_s = np.ascontiguousarray(act_s[grid.order])
            wake_s = np.zeros(grid.order.size, dtype=bool)
            wake_walk(opened, srt["position"], lev, owned_s, act_s, radius, self.limiter,
                      grid.cell_coord, grid.cell_start, grid.dims, grid.offsets, wake_s)
            w = np.zeros(grid.order.size, dtype=bool)
            w[grid.order] = wake_s
            woken |= w[:n_owned]
        if woken.any():
            self._shorten(sim, woken)
        # counted over the ranks at the substep's close, in the active count's reduction
        self.woken_here = int(woken.sum())
        return active | woken

    @staticmethod
    def _lonely_with_company(s, srt, grid, where, active, radius) -> np.ndarray:
        """Idle particles that had no neighbour at their last density (density 0) and
        have one now: their stale zero density must not enter anyone's sums."""
        out = np.zeros(s.n, dtype=bool)
        lonely = np.flatnonzero(~active & ~(s["density"] > 0.0))
        if lonely.size:
            rows = where[lonely]  # their sorted rows
            order = np.argsort(rows, kind="stable")
            n = neighbour_counts_of(rows[order], srt["position"], radius, grid.cell_coord,
                                    grid.cell_start, grid.dims, grid.offsets)
            out[lonely[order][n > 0]] = True
        return out

    def _shorten(self, sim, woken) -> None:
        """End the woken particles' steps now: their opening kick becomes the half of the
        step they took."""
        s = sim.store
        now = self.tick(sim)
        unit = self.unit(sim)
        ts = s["tick_start"][woken]
        old = 0.5 * (s["tick_end"][woken] - ts) * unit
        new = 0.5 * (now - ts) * unit
        a = s["acceleration"][woken]
        v0 = kick_velocity(s["velocity"][woken], a, sim.frame_rotation, -old)
        s["velocity"][woken] = kick_velocity(v0, a, sim.frame_rotation, new)
        du = s["du_dt"][woken]
        s["internal_energy"][woken] = s["internal_energy"][woken] - du * old + du * new
        s["tick_end"][woken] = now


def _level_error(sim, rows, dt, finest):
    from psph.simulation import SimulationError

    i = int(rows[np.argmin(dt[rows])])
    s = sim.store
    return SimulationError(
        f"particle id {s['ids'][i]} at {s['position'][i, :sim.dim]} needs a time step "
        f"{dt[i]:.3g} at t = {sim.time:.6g}, below the finest step of the block hierarchy "
        f"({finest:.3g}, the cycle / 2^{MAX_LEVELS}): a time-step collapse; check the state "
        "near that particle")


def substep(sim, dt_limit=None) -> float:
    """Advance ``sim`` to the next tick at which a particle's step ends; returns the time
    advanced."""
    from psph.simulation import SimulationError

    clock = sim.block
    s = sim.store
    c = sim.counters
    dom = sim.domain
    T = clock.tick(sim)
    dtl = s["dt_limit"]
    if T == 0:
        # a new cycle: every particle is synchronised; Delta covers the slowest particle
        # but leaves the fastest within the scene's levels
        c["block_levels"] = K = clock.levels
        hi = dom.max(float(dtl.max()) if s.n else 0.0)
        lo = dom.min(float(dtl.min()) if s.n else math.inf)
        delta = min(sim.physics.dt_max, hi, math.ldexp(lo, K))
        if dt_limit is not None:
            delta = min(delta, float(dt_limit))
        if not (math.isfinite(delta) and delta > 0):
            raise SimulationError(f"block cycle length {delta} at t = {sim.time}: nothing "
                                  "limits the time step; set [time] dt_max")
        c["block_t0"] = float(sim.time)
        c["block_delta"] = float(delta)

    # 1. open
    opening = s["tick_end"] == T
    rows = np.flatnonzero(opening)
    lev = levels_for(dtl[rows], float(c["block_delta"]), MAX_LEVELS)
    if sim.physics.dt_min > 0:
        low = dom.min(float(dtl[rows].min()) if rows.size else math.inf)
        if low < sim.physics.dt_min:
            from psph.guards import timestep_collapse
            raise SimulationError(timestep_collapse(sim, low))
    need = int(dom.max(float(lev.max()) if rows.size else 0.0))
    if need > MAX_LEVELS:
        # every rank stops here, before anything has changed, so that the run can write
        # the checkpoint of the state this substep started from; the rank that holds the
        # particle names it, the others add nothing to the agreed message (psph.run)
        if rows.size and lev.max() > MAX_LEVELS:
            raise _level_error(sim, rows, dtl, math.ldexp(float(c["block_delta"]), -MAX_LEVELS))
        raise SimulationError("")
    if need > clock.depth(sim):
        T = refine(sim, need)
    K = clock.depth(sim)
    unit = clock.unit(sim)
    if rows.size:
        lev = np.maximum(lev, s["neighbour_level"][rows] - clock.limiter)
        if T > 0:
            lev = np.maximum(lev, s["time_level"][rows] - 1)
        lev = np.minimum(np.maximum(lev, aligned_level(T, K)), K)
        s["time_level"][rows] = lev
        s["tick_start"][rows] = T
        s["tick_end"][rows] = T + np.left_shift(1, K - lev)
    # (every rank kicks, with or without rows: the walls' impulse is a global sum)
    _kick_rows(sim, rows, 0.5 * (s["tick_end"][rows] - T) * unit)
    c["block_opened_at"] = T

    # 2. drift
    nxt = dom.min(float(s["tick_end"].min()) if s.n else math.inf)
    T1 = int(nxt) if math.isfinite(nxt) else 1 << K
    dt = (T1 - T) * unit
    fixed = s["fixed"]
    if fixed.any():
        move = ~fixed
        s["position"][move] += s["velocity"][move] * dt
    else:
        s["position"] += s["velocity"] * dt
    dom.wrap(s["position"])
    dom.migrate(s)
    c["block_tick"] = T1
    sim.time = c["block_t0"] + T1 * unit
    sim.apply_boundaries(None)
    new = s["tick_end"] == 0
    if new.any():
        s["tick_start"][new] = T1
        s["tick_end"][new] = T1
        s["time_level"][new] = 0

    # 3. forces at T' for the active particles, everything predicted to T'
    active = s["tick_end"] == T1
    tau = clock.predict_tau(sim)
    fixed = s["fixed"]
    if fixed.any():
        move = ~fixed
        v_pred = s["velocity"].copy()
        v_pred[move] = kick_velocity(s["velocity"][move], s["acceleration"][move],
                                     sim.frame_rotation, tau[move])
    else:
        v_pred = kick_velocity(s["velocity"], s["acceleration"], sim.frame_rotation, tau)
    u_pred = s["internal_energy"] + s["du_dt"] * tau
    # idle particles' densities, predicted from the rate between their last two
    # evaluations (a stale density makes the forces, energy and momentum errors
    # first order in dt; predicted, second)
    rho_c = s["density"].copy()
    idle = ~active
    since = (T1 - s["tick_start"][idle]) * unit
    s["density"][idle] = np.maximum(rho_c[idle] + s["density_rate"][idle] * since,
                                    0.5 * rho_c[idle])
    active = sim.compute_forces(v_pred, u_pred, active=active)
    rows = np.flatnonzero(active)
    span = (T1 - s["tick_start"][rows]) * unit
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where((span > 0) & (rho_c[rows] > 0),
                        (s["density"][rows] - rho_c[rows]) / span, 0.0)
    s["density_rate"][rows] = rate
    s["density"][~active] = rho_c[~active]

    # 4. close
    rows = np.flatnonzero(active)
    tau = 0.5 * (s["tick_end"][rows] - s["tick_start"][rows]) * unit
    _kick_rows(sim, rows, tau)
    s["tick_start"][rows] = T1
    sim.block_dt_limits(rows)
    c["block_substeps"] = int(c.get("block_substeps", 0)) + 1
    # one reduction for both counters: every rank's, so a checkpoint holds the same
    # figures on any rank count
    total = dom.sum(np.array([rows.size, getattr(clock, "woken_here", 0)], dtype=np.float64))
    c["block_active"] = int(c.get("block_active", 0)) + int(total[0])
    if total[1]:
        c["block_woken"] = int(c.get("block_woken", 0)) + int(total[1])
    clock.woken_here = 0
    if T1 == 1 << K:
        # the cycle's end: everyone is synchronised; the ticks start again at 0
        sim.time = c["block_t0"] + float(c["block_delta"])
        c["block_tick"] = 0
        s["tick_start"] = 0
        s["tick_end"] = 0
    check_internal_energy(sim, sim.time)
    return dt


def refine(sim, levels: int) -> int:
    """Give the current cycle ``levels`` levels: every tick count times 2^(levels - K).
    Returns the current tick in the new units."""
    c = sim.counters
    s = sim.store
    m = levels - int(c["block_levels"])
    for f in ("tick_start", "tick_end"):
        s[f] = np.left_shift(s[f], m)
    c["block_tick"] = int(c["block_tick"]) << m
    c["block_opened_at"] = int(c.get("block_opened_at", 0)) << m
    c["block_levels"] = levels
    c["block_refined"] = int(c.get("block_refined", 0)) + 1
    return int(c["block_tick"])


def _kick_rows(sim, rows, tau) -> None:
    """Half kicks of length ``tau`` (one per row) of ``rows``; fixed particles keep their
    velocity and the walls take up m a tau (a global sum, as in the global kick)."""
    s = sim.store
    if not sim.walls:
        # no wall anywhere: every row moves, and the walls' sum (of zeros) is skipped
        s["velocity"][rows] = kick_velocity(s["velocity"][rows], s["acceleration"][rows],
                                            sim.frame_rotation, tau)
        s["internal_energy"][rows] += s["du_dt"][rows] * tau
        return
    fixed = s["fixed"][rows]
    f = rows[fixed]
    local = np.sum(s["mass"][f, None] * s["acceleration"][f] * tau[fixed][:, None], axis=0) \
        if f.size else np.zeros(3)
    sim.wall_impulse += sim.domain.sum(local)
    mv = rows[~fixed]
    s["velocity"][mv] = kick_velocity(s["velocity"][mv], s["acceleration"][mv],
                                      sim.frame_rotation, tau[~fixed])
    s["internal_energy"][rows] += s["du_dt"][rows] * tau
