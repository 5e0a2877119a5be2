"""The step loop (docs/architecture.md section 2): kick, drift, boundaries, ghosts, density, forces, kick.

:class:`Simulation` owns the particle store, the clock, the resolved physics
and the scene's list of terms (:mod:`psph.physics.terms`); a *domain*
(:class:`psph.decomposition.serial.SerialDomain` or
:class:`psph.decomposition.domain.MPIDomain`) owns everything that crosses a
rank boundary.  One force evaluation (:meth:`Simulation.compute_forces`):

1. ghost exchange 1 (positions, velocities, masses, h, ids)
2. density pass (hydro), equation of state; gradient pass (physical viscosity)
3. ghost exchange 2 (density, pressure, sound speed, and what the terms need)
4. force pass (hydro; physical viscosity); external pass (gravity)

Output handlers (snapshots, statistics, checkpoints) are asked "are you due?"
after each step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from psph import integrate
from psph.blocksteps import FIELDS as BLOCK_FIELDS, BlockClock
from psph.kernels import get_kernel
from psph.neighbours import (MAX_CELLS, GridTooLarge, build_cell_grid, median_bin_edge,
                             support_histogram, take_sorted)
from psph.particles import ParticleStore
from psph.physics.asph import FORMS as ADAPTIVE_FORMS, GRAD_H, NOT_CONVERGED, OUTGREW, \
    SYMMETRISED, SYMMETRISED_OMEGA
from psph.physics.asph import (density_symmetrised, hydro_forces_variable_h, omega_grad_h,
                               symmetric_pairs,
                               solve_smoothing_lengths)
from psph.physics.capped import cap_radii2, density_capped, hydro_forces_capped
from psph.physics.density import (KEEP_ROWS, NOTHING_KEPT, density_sum, density_sum_keep,
                                  volume_self_term)
from psph.physics.eos import IDEAL, ISOTHERMAL, LOCALLY_ISOTHERMAL, pressure_and_sound_speed
from psph.physics.hydro import AV_FORMS, hydro_forces_kept
from psph.physics.pairs_once import (density_pairs_once, half_offsets, hydro_pairs_once,
                                     target_slots)
from psph.physics.terms import PASSES, build_terms
from psph.setups import build_initial_conditions


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.atleast_1d(v)) + "]"


#: the largest share of a particle's initial density its self term m W(0) may have
#: (:meth:`Simulation._check_sampling`): the paper's cubic tube at h = dx has 0.67,
#: the Gaussian at h = 0.5 dx, which runs to a wrong answer, 0.96
SELF_SHARE_MAX = 0.9

#: adaptive h: the neighbour search reaches this factor beyond the largest support
#: (h changes within a step); a particle whose h outgrows it widens the search by
#: WIDEN_FACTOR and the solve is redone, at most WIDEN_MAX times per evaluation
H_HEADROOM = 1.25
WIDEN_FACTOR = 2.0
WIDEN_MAX = 6

#: adaptive h: the grid's cells are this fraction of the median support (each particle
#: walks the cells its own support reaches, so cells of the largest support, whose
#: walk holds every particle when a few have grown large, are avoided)
ADAPTIVE_CELL = 1.0
#: quarter octaves: the median support is rounded up to 2^(k/4) (a histogram of
#: these bins summed over the ranks, so every rank gets the same cells)
CELL_BINS_PER_OCTAVE = 4


class SimulationError(RuntimeError):
    """The run cannot continue (e.g. a negative internal energy); the message says why."""


#: [kernel] self_term = "shepard": the volumes V_j come from the cubic spline at this many h
#: (support 4 h: the cutoff must be at least 4; at 2 h the cubic's own density error on a
#: 0.3 dx jittered lattice is below 1 % from h = dx, at h it is 4-8 %)
SHEPARD_H = 2.0


@dataclass
class Physics:
    """The numbers the loops need, resolved once from the scene."""

    kernel: object
    eos: int
    gamma: float
    sound_speed: float
    pressure: bool
    av: int
    alpha: float
    beta: float
    xi: float
    courant: float
    force: float
    dt_max: float
    energy: float
    cells_per_cutoff: int
    volume_self_term: bool = False
    #: [kernel] self_term = "shepard": GASPHER's sum over sum_j V_j W_ij, V_j = m_j / rho_j
    #: of the cubic spline at SHEPARD_H h (two more density passes and a ghost exchange)
    shepard: bool = False
    isolated_ballistic: bool = False
    min_neighbours: int = 1
    dt_min: float = 0.0
    #: adaptive h (ASPH, psph.physics.asph): rho h^d = m eta^d solved each evaluation
    adaptive: bool = False
    eta: float = 1.2
    h_tolerance: float = 1e-8
    h_iterations: int = 100
    adaptive_form: int = 0
    #: Morris & Monaghan (1997) viscosity switch, artificial conduction (Price 2008)
    av_switch: bool = False
    cullen_dehnen: bool = False
    alpha_min: float = 0.1
    av_decay: float = 0.1
    conduction: float = 0.0
    #: the paper's neighbour cap (psph.physics.capped): K nearest, symmetrised; 0: off
    neighbour_cap: int = 0
    #: [parallel] reproducibility = "fast": density and forces each pair once, fastmath
    #: (psph.physics.pairs_once); results no longer bitwise independent of the rank count
    fast: bool = False

    @property
    def general_loop(self) -> bool:
        """The force pass runs psph.physics.asph's loop (adaptive h, switch, conduction)."""
        return self.adaptive or self.av_switch or self.conduction > 0

    @classmethod
    def from_scene(cls, scene):
        k = scene.kernel
        self_term = {"auto": None, "include": True, "exclude": False, "volume": False,
                     "shepard": False}[k.self_term]
        kernel = get_kernel(k.type, scene.dim, k.cutoff, k.normalisation, self_term)
        return cls(
            kernel=kernel,
            eos={"ideal": IDEAL, "isothermal": ISOTHERMAL,
                 "locally_isothermal": LOCALLY_ISOTHERMAL}[scene.eos.type],
            gamma=scene.eos.gamma,
            sound_speed=scene.eos.sound_speed,
            pressure=scene.physics.pressure,
            av=AV_FORMS[scene.physics.artificial_viscosity],
            alpha=scene.physics.alpha,
            beta=scene.physics.beta,
            xi=scene.physics.xi,
            courant=scene.time.courant,
            force=scene.time.force,
            dt_max=scene.time.dt_max,
            energy=scene.time.energy,
            cells_per_cutoff=k.cells_per_cutoff,
            volume_self_term=k.self_term == "volume",
            shepard=k.self_term == "shepard",
            isolated_ballistic=scene.physics.isolated_particles == "ballistic",
            min_neighbours=k.min_neighbours,
            dt_min=scene.time.dt_min,
            adaptive=k.smoothing == "adaptive",
            eta=k.eta,
            h_tolerance=k.h_tolerance,
            h_iterations=k.h_iterations,
            adaptive_form=ADAPTIVE_FORMS[k.adaptive_form],
            av_switch=scene.physics.av_switch != "none",
            cullen_dehnen=scene.physics.av_switch == "cullen_dehnen",
            alpha_min=scene.physics.alpha_min,
            av_decay=scene.physics.av_decay,
            conduction=scene.physics.conduction,
            neighbour_cap=k.neighbour_cap,
            fast=scene.parallel.reproducibility == "fast",
        )


@dataclass
class PassContext:
    """One force evaluation's sorted particle set (owned + ghosts) and its cell grid.

    ``targets`` are the sorted rows of the owned particles, in sorted order;
    ``perm`` maps them back: ``store[f][perm] = values_in_target_order``.
    ``order`` sorts an owned-then-ghosts array into the grid's order; ``offsets``
    (the cells a walk of the whole cutoff visits) come from ``grid`` when asked for.
    """

    kernel: object
    targets: np.ndarray
    perm: np.ndarray
    order: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    mass: np.ndarray
    h: np.ndarray
    cell_coord: np.ndarray
    cell_start: np.ndarray
    dims: np.ndarray
    grid: object
    #: the density pass's selected rows of each target (empty: none kept), for the
    #: passes that walk the same kernel's support
    kept_start: np.ndarray = field(default_factory=lambda: NOTHING_KEPT[0])
    kept_rows: np.ndarray = field(default_factory=lambda: NOTHING_KEPT[1])

    @property
    def offsets(self) -> np.ndarray:
        return self.grid.offsets


class Simulation:
    """A run: particles, clock, physics and a domain.

    Parameters
    ----------
    scene : psph.scene.Scene
    domain : object, optional
        Defaults to a :class:`SerialDomain` over the setup's box.
    store : ParticleStore, optional
        Start from these particles instead of the scene's setup (resume).
    time, step, dt : optional
        The clock to start from; dt defaults to :meth:`next_dt` of the state.
    box : (box_lo, box_hi), optional
        The domain box; required with ``store`` (the setup is not run).
    wall_impulse : (3,) array, optional
        Momentum taken up by fixed particles so far (default zero).
    restored : bool, default False
        The store already holds this state's density, forces and signal speeds
        exactly as the uninterrupted run computed them (a checkpoint): they are
        kept, not recomputed.  They were computed from the predicted velocity and
        internal energy of the last step (KDK), so recomputing them from the
        final values would change the next step's bits.  Requires ``dt``.
    """

    def __init__(self, scene, domain=None, store=None, time=0.0, step=0, dt=None, *,
                 box=None, wall_impulse=None, restored=False):
        self.scene = scene
        self.dim = scene.dim
        self.physics = Physics.from_scene(scene)
        self.time = float(time)
        self.step_count = int(step)
        self.wall_impulse = np.zeros(3) if wall_impulse is None else \
            np.array(wall_impulse, dtype=float)
        #: open-system budget (injected / accreted / ejected mass and energy, ...);
        #: global values, saved in checkpoints
        self.counters = {}
        if store is not None:
            if box is None:
                raise ValueError("Simulation(store=...) needs box=(box_lo, box_hi)")
            self.box_lo, self.box_hi = (np.asarray(b, dtype=float) for b in box)
            if domain is None:
                from psph.decomposition.serial import SerialDomain
                periodic = [a in scene.boundaries.periodic for a in ("x", "y", "z")]
                domain = SerialDomain(self.box_lo, self.box_hi, periodic, self.dim)
        if restored and dt is None:
            raise ValueError("Simulation(restored=True) needs the stored dt")
        if store is None:
            ic = build_initial_conditions(scene)
            self.box_lo, self.box_hi = ic.box_lo, ic.box_hi
            if domain is None:
                from psph.decomposition.serial import SerialDomain
                periodic = [a in scene.boundaries.periodic for a in ("x", "y", "z")]
                domain = SerialDomain(ic.box_lo, ic.box_hi, periodic, self.dim)
            store = domain.scatter_initial(ic) if hasattr(domain, "scatter_initial") else \
                ParticleStore.from_arrays(ic.arrays)
        elif domain is not None and hasattr(domain, "distribute"):
            # a given store (resume) may be in any layout: the MPI domain
            # decomposes it and moves each particle to its owner
            store = domain.distribute(store)
        self.domain = domain
        self.store = store
        #: some rank holds fixed (wall) particles; none is ever created later, so without
        #: them at the start the block kicks skip the walls' impulse (a global sum of zeros)
        self.walls = bool(self.domain.max(float(store["fixed"].any()) if store.n else 0.0))
        self.terms = build_terms(scene)
        t = scene.time
        #: the block time-step hierarchy (psph.blocksteps), or None: one global step
        self.block = BlockClock(t.block_levels, t.block_limiter) if t.block_steps else None
        if self.block is not None:
            for f in BLOCK_FIELDS:
                store.add_field(f)
            BlockClock.start(self)
        self.hydro = self.terms[0]
        self._pass = {p: [t for t in self.terms if p in t.passes] for p in PASSES}
        for t in self.terms:
            for f in t.fields:
                store.add_field(f)
        self.frame_rotation = sum(t.frame_rotation for t in self.terms)
        #: the disc thermodynamics (locally isothermal or cooling), or None
        self.thermal = self.term("thermal")
        self.cutoff = self.physics.kernel.radius(float(np.max(store["smoothing_length"]))
                                                 if store.n else scene.kernel.h)
        self.cutoff = self.domain.max(self.cutoff)
        if self.physics.av_switch and not restored:
            store["av_alpha"] = self.physics.alpha_min   # a switch starts from its floor
        if not restored:
            # new particles get ids above every initial one (the injectors' id formula)
            self.counters["id_base"] = int(self.domain.max(
                float(store["ids"].max()) if store.n else -1.0)) + 1
            if self.thermal is not None:
                self.thermal.initial(self)
            self.apply_boundaries(0.0)
            self.compute_forces()
            self._check_sampling()
            if self.block is not None:
                self.block_dt_limits(slice(None))
        self.dt = float(dt) if dt is not None else self.next_dt()

    def term(self, name: str):
        """The scene's term of that name, or None when the scene does not have it."""
        return next((t for t in self.terms if t.name == name), None)

    def apply_boundaries(self, dt_half) -> None:
        """The boundary pass: sinks, merging, injection (may change the particle set).

        ``dt_half`` is the time from the particles' last kick to now (None with block
        steps: each particle's own, :meth:`predict_tau`)."""
        for t in self._pass["boundary"]:
            t.boundary(self, dt_half)

    @property
    def synchronised(self) -> bool:
        """Every particle's step ends now (always true with one global step)."""
        return self.block is None or BlockClock.tick(self) == 0

    def predict_tau(self, dt_half):
        """The time from each particle's last kick to now: ``dt_half`` (a number) with one
        global step, one value per owned particle with block steps."""
        return dt_half if self.block is None else self.block.predict_tau(self)

    def at_step_end(self) -> np.ndarray:
        """Owned particles whose step ends now (all of them with one global step)."""
        if self.block is None:
            return np.ones(self.store.n, dtype=bool)
        return self.block.at_step_end(self)

    def kick_internal_energy(self, tau, last: bool = False) -> None:
        """u of a half kick of ``tau``: u += (du/dt) tau, or the disc thermodynamics'
        update (:mod:`psph.physics.thermal`); ``last``: the step's closing kick."""
        s = self.store
        if self.thermal is None:
            s["internal_energy"] += s["du_dt"] * tau
        else:
            self.thermal.kick(self, tau, last)

    def predict_internal_energy(self, tau) -> np.ndarray:
        """u at the end of the step for the force evaluation, ``tau`` after the first
        half kick, at the drifted positions."""
        s = self.store
        if self.thermal is None:
            return s["internal_energy"] + s["du_dt"] * tau
        return self.thermal.predict(self, tau)

    def potential(self, pos) -> np.ndarray:
        """External potential (per unit mass) at positions ``pos``; zero without gravity."""
        phi = np.zeros(len(pos))
        for t in self._pass["potential"]:
            phi += t.potential(pos)
        return phi

    # -- the physics of one force evaluation ------------------------------
    def compute_forces(self, velocity=None, internal_energy=None, active=None):
        """Density, equation of state and forces at the current positions.

        ``velocity`` and ``internal_energy`` are the predicted values at the
        end of the step (KDK); they default to the stored ones.  ``active``
        (block steps): the owned particles whose density and forces are
        computed, before the limiter's wake-ups; the others keep theirs.
        Returns the mask of the particles computed (None: all).
        """
        s = self.store
        ph = self.physics
        k = ph.kernel
        vel = s["velocity"] if velocity is None else velocity
        u = s["internal_energy"] if internal_energy is None else internal_energy
        owned = {"position": s["position"], "velocity": vel, "mass": s["mass"],
                 "smoothing_length": s["smoothing_length"], "ids": s["ids"]}
        if self.block is not None:
            owned["time_level"] = s["time_level"]
            owned["tick_start"] = s["tick_start"]
        if ph.adaptive:
            if active is not None:
                raise SimulationError("adaptive h does not run with block time steps")
            # the search must reach the largest support: h_max of the last solve (global)
            self._adaptive_reach()
        for widen in range(WIDEN_MAX + 1):
            ghosts, grid, srt, where, perm = self._neighbour_set(owned)
            if not ph.adaptive:
                break
            solved = solve_smoothing_lengths(
                where[perm], srt["position"], srt["mass"], srt["smoothing_length"],
                grid.cell_coord, grid.cell_start, grid.dims, grid.cell_size, k.code, k.dim,
                k.norm, k.support, self.cutoff, ph.eta, ph.h_tolerance, ph.h_iterations)
            status = solved[4]
            if not self.domain.max(float(np.any(status == OUTGREW))):
                break
            if widen == WIDEN_MAX:
                self._h_failure(solved, perm, OUTGREW)
            self.cutoff *= WIDEN_FACTOR
        if active is not None:
            # block steps: only the active particles (and those the limiter wakes)
            active = self.block.activate(self, srt, grid, where, active, self.cutoff)
            perm = perm[active[perm]]
        targets = where[perm]
        pairs = None
        if ph.adaptive:
            if np.any(status == NOT_CONVERGED):
                self._h_failure(solved, perm, NOT_CONVERGED)
            h_new, rho, drho_dh, nngb = solved[:4]
            s["smoothing_length"][perm] = h_new
            h_ghosts = self.domain.ghost_update({"h": s["smoothing_length"]})["h"]
            srt["smoothing_length"] = np.ascontiguousarray(
                np.concatenate((s["smoothing_length"], h_ghosts))[grid.order])
        if ph.general_loop:
            # the rows whose larger support reaches a target: for the density and forces
            pairs = symmetric_pairs(targets, srt["position"], srt["smoothing_length"],
                                    k.support, grid.cell_size, grid.cell_coord,
                                    grid.cell_start, grid.dims)
        ctx = PassContext(k, targets, perm, grid.order, srt["position"], srt["velocity"],
                          srt["mass"], srt["smoothing_length"], grid.cell_coord,
                          grid.cell_start, grid.dims, grid)

        self.hydro.count("density")
        kept_start, kept_rows = NOTHING_KEPT
        if ph.neighbour_cap:
            r2cap = self._cap_radii(targets, perm, grid, srt)
            rho, nngb = density_capped(targets, srt["position"], srt["mass"],
                                       srt["smoothing_length"], r2cap, grid.cell_coord,
                                       grid.cell_start, grid.dims, grid.offsets, k.code, k.dim,
                                       k.norm, k.support, k.self_term)
        elif ph.fast:
            fast = self._fast_pairs(targets, srt, grid)
            # (each target's half of its pairs kept for the force pass, as below)
            rho, nngb, kept_start, kept_rows = density_pairs_once(
                targets, fast[0], srt["position"], srt["mass"], srt["smoothing_length"],
                grid.cell_coord, grid.cell_start, grid.dims, *fast[1], k.code, k.dim, k.norm,
                k.support, k.self_term, self._kept_buffer(len(targets)))
        elif not ph.adaptive:
            # the selected rows are kept for the force pass (same targets, cutoff and
            # positions) within a memory budget: it then skips its own selection
            rho, nngb, kept_start, kept_rows = density_sum_keep(
                targets, srt["position"], srt["mass"], srt["smoothing_length"], grid.cell_coord,
                grid.cell_start, grid.dims, grid.offsets, k.code, k.dim, k.norm, k.support,
                k.self_term, self._kept_buffer(len(targets)))
        elif ph.adaptive_form == GRAD_H:
            # the gather density of the solve (eq. A10 at h_i), and Omega_i (eq. A22-A23)
            s["omega"][perm] = omega_grad_h(h_new, rho, drho_dh, self.dim)
        else:
            if ph.adaptive_form == SYMMETRISED_OMEGA:
                # Omega_i of the solve's gather density, before rho becomes the A19 sum
                s["omega"][perm] = omega_grad_h(h_new, rho, drho_dh, self.dim)
            rho = density_symmetrised(targets, srt["position"], srt["mass"],
                                      srt["smoothing_length"], grid.cell_coord, grid.cell_start,
                                      grid.dims, grid.cell_size, k.code, k.dim, k.norm,
                                      k.support, pairs)
        if ph.volume_self_term:
            h_t = srt["smoothing_length"][targets]
            rho = volume_self_term(rho, srt["mass"][targets], h_t, self.dim)
        elif ph.shepard:
            rho = self._shepard_density(rho, targets, perm, srt, grid)
        s["density"][perm] = rho
        s["neighbours"][perm] = nngb
        if not ph.fast:
            # (the fast mode keeps half of each target's pairs: not the other passes' rows)
            ctx.kept_start, ctx.kept_rows = kept_start, kept_rows
        self._check_isolated()
        pressure_and_sound_speed(ph.eos, ph.gamma, ph.sound_speed, s["density"], u,
                                 s["pressure"], s["sound_speed"])
        du_dt = np.zeros(s.n)
        for t in self._pass["gradient"]:
            t.gradient(s, ctx, srt["velocity"], du_dt)

        pres = s["pressure"] if ph.pressure else np.zeros(s.n)
        carried = {"density": s["density"], "pressure": pres, "sound_speed": s["sound_speed"]}
        with_omega = ph.adaptive and ph.adaptive_form in (GRAD_H, SYMMETRISED_OMEGA)
        if with_omega:
            carried["omega"] = s["omega"]
        if ph.av_switch:
            carried["av_alpha"] = s["av_alpha"]
        if ph.cullen_dehnen:
            carried["div_v"] = s["div_v"]
        if ph.conduction > 0:
            carried["u"] = u
        for t in self._pass["force"]:
            carried.update({f: s[f] for f in t.ghost_fields})
        second = self.domain.ghost_update(carried)
        rho_s = take_sorted(s["density"], second["density"], grid.order)
        p_s = take_sorted(pres, second["pressure"], grid.order)
        c_s = take_sorted(s["sound_speed"], second["sound_speed"], grid.order)
        self.hydro.count("force")
        if ph.general_loop:
            def sorted_field(name):
                return np.concatenate((carried[name], second[name]))[grid.order]

            omega_s = sorted_field("omega") if with_omega else rho_s
            acc_t, dudt_t, vsig, divv = hydro_forces_variable_h(
                targets, srt["position"], srt["velocity"], srt["mass"], srt["smoothing_length"],
                rho_s, p_s, c_s, omega_s, grid.cell_coord, grid.cell_start, grid.dims,
                grid.cell_size, k.code, k.dim, k.norm, k.support,
                ph.adaptive_form if ph.adaptive else SYMMETRISED, ph.av, ph.alpha, ph.beta,
                ph.xi, ph.av_switch, sorted_field("av_alpha") if ph.av_switch else None,
                ph.conduction, sorted_field("u") if ph.conduction > 0 else None, pairs)
            if ph.cullen_dehnen:
                self._cullen_dehnen(targets, perm, srt, grid, rho_s, c_s,
                                    sorted_field("div_v"))
            elif ph.av_switch:
                self._switch_rate(perm, divv)
        elif ph.neighbour_cap:
            acc_t, dudt_t, vsig = hydro_forces_capped(
                targets, srt["position"], srt["velocity"], srt["mass"], srt["smoothing_length"],
                rho_s, p_s, c_s, r2cap, grid.cell_coord, grid.cell_start, grid.dims,
                grid.offsets, k.code, k.dim, k.norm, k.support, ph.av, ph.alpha, ph.beta, ph.xi)
        elif ph.fast:
            acc_t, dudt_t, vsig = hydro_pairs_once(
                targets, fast[0], srt["position"], srt["velocity"], srt["mass"],
                srt["smoothing_length"], rho_s, p_s, c_s, grid.cell_coord, grid.cell_start,
                grid.dims, *fast[1], k.code, k.dim, k.norm, k.support, ph.av, ph.alpha,
                ph.beta, ph.xi, kept_start, kept_rows)
        else:
            acc_t, dudt_t, vsig = hydro_forces_kept(
                targets, srt["position"], srt["velocity"], srt["mass"], srt["smoothing_length"],
                rho_s, p_s, c_s, grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
                k.code, k.dim, k.norm, k.support, ph.av, ph.alpha, ph.beta, ph.xi, kept_start,
                kept_rows)
        acc = np.empty((s.n, 3))
        acc[perm] = acc_t
        du_dt[perm] += dudt_t
        for t in self._pass["force"][1:]:
            t.force(s, ctx, second, acc, du_dt)
        if active is None:
            for t in self._pass["external"]:
                t.external(self, s["position"], acc)
            s["acceleration"] = acc
            if self.thermal is not None:
                s["heating"] = du_dt
            s["du_dt"] = du_dt if ph.eos == IDEAL else 0.0
        else:
            rows = np.flatnonzero(active)
            acc_a = acc[rows]
            for t in self._pass["external"]:
                t.external(self, s["position"][rows], acc_a)
            s["acceleration"][rows] = acc_a
            if self.thermal is not None:
                s["heating"][rows] = du_dt[rows]
            s["du_dt"][rows] = du_dt[rows] if ph.eos == IDEAL else 0.0
        s["signal_speed"][perm] = vsig
        if self.block is not None:
            self._block_limits(ctx, srt)
        return active

    def _switch_rate(self, perm, divv) -> None:
        """d alpha_i / dt of the Morris & Monaghan (1997) switch, bounded by alpha:

            d alpha_i/dt = -(alpha_i - alpha_min) / tau_i + max(-div v_i, 0) (alpha - alpha_i),
            tau_i = h_i / (av_decay c_i).
        """
        s = self.store
        ph = self.physics
        a = s["av_alpha"][perm]
        c = s["sound_speed"][perm]
        h = s["smoothing_length"][perm]
        with np.errstate(divide="ignore", invalid="ignore"):
            decay = np.where(c > 0, (a - ph.alpha_min) * ph.av_decay * c / h, 0.0)
        s["av_alpha_rate"][perm] = -decay + np.maximum(-divv, 0.0) * (ph.alpha - a)

    def _cullen_dehnen(self, targets, perm, srt, grid, rho_s, c_s, div_prev) -> None:
        """The Cullen & Dehnen (2010) switch: alpha_i for the next evaluation, from the
        change of div v since the last one (``self.drift_dt`` ago; 0 at the start)."""
        from psph.physics.asph import cullen_dehnen_alpha, cullen_dehnen_sums

        s = self.store
        ph = self.physics
        k = ph.kernel
        grad, r_sign, vsig = cullen_dehnen_sums(
            targets, srt["position"], srt["velocity"], srt["mass"], srt["smoothing_length"],
            rho_s, c_s, div_prev, grid.cell_coord, grid.cell_start, grid.dims, grid.cell_size,
            k.code, k.dim, k.norm, k.support)
        div_new = grad[:, 0] + grad[:, 4] + grad[:, 8]
        s["av_alpha"][perm] = cullen_dehnen_alpha(
            s["av_alpha"][perm], div_new, s["div_v"][perm], grad, r_sign, vsig,
            s["smoothing_length"][perm], getattr(self, "drift_dt", 0.0), self.dim, ph.alpha,
            ph.alpha_min, 0.5 * ph.av_decay)
        s["div_v"][perm] = div_new

    def _cap_radii(self, targets, perm, grid, srt) -> np.ndarray:
        """The neighbour cap's R^2 of every sorted row: the owned ones' from their
        neighbours, the ghosts' from their owners (one more ghost exchange)."""
        s = self.store
        ph = self.physics
        r2 = np.empty(s.n)
        r2[perm] = cap_radii2(targets, srt["position"], srt["smoothing_length"],
                              grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
                              ph.kernel.support, ph.neighbour_cap)
        ghosts = self.domain.ghost_update({"cap_radius2": r2})["cap_radius2"]
        return np.ascontiguousarray(np.concatenate((r2, ghosts))[grid.order])

    def _shepard_density(self, rho, targets, perm, srt, grid) -> np.ndarray:
        """rho_i = sum_j!=i m_j W_ij / sum_j!=i V_j W_ij, V_j = m_j / rho_j of the cubic spline
        at SHEPARD_H h: a uniform gas reads the cubic spline's density at that h whatever
        GASPHER's own lattice sum (docs/method.md, "The Shepard self term")."""
        from psph.kernels import get_kernel

        s = self.store
        k = self.physics.kernel
        cub = get_kernel("cubic", self.dim)
        rho_cubic, _ = density_sum(targets, srt["position"], srt["mass"],
                                   SHEPARD_H * srt["smoothing_length"], grid.cell_coord,
                                   grid.cell_start,
                                   grid.dims, grid.offsets, cub.code, cub.dim, cub.norm,
                                   cub.support, True)
        volume = np.empty(s.n)
        volume[perm] = srt["mass"][targets] / rho_cubic
        ghosts = self.domain.ghost_update({"volume": volume})["volume"]
        volume_s = np.ascontiguousarray(np.concatenate((volume, ghosts))[grid.order])
        weight, _ = density_sum(targets, srt["position"], volume_s, srt["smoothing_length"],
                                grid.cell_coord, grid.cell_start, grid.dims, grid.offsets,
                                k.code, k.dim, k.norm, k.support, False)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(weight > 0.0, rho / weight, 0.0)

    def _fast_pairs(self, targets, srt, grid):
        """The fast mode's (slot of each sorted row, half-stencil offsets); its loops take
        one h for every pair, so a run whose h differ between particles stops here."""
        h = srt["smoothing_length"]
        if h.size and not np.all(h == h[0]):
            raise SimulationError(
                "[parallel] reproducibility = 'fast' needs one smoothing length for every "
                f"particle (found {h.min():g} .. {h.max():g}); use reproducibility = "
                "'bitwise'")
        return target_slots(targets, h.size), half_offsets(grid.offsets)

    def _kept_buffer(self, n_targets: int) -> np.ndarray:
        """The density pass's buffer of kept rows: KEEP_ROWS per target, kept from step to
        step (allocated anew it would cost a page fault every 4 KiB each step)."""
        need = KEEP_ROWS * n_targets
        room = KEEP_ROWS * max(n_targets, self.store.n)
        buf = getattr(self, "_kept", None)
        if buf is None or buf.size < need or buf.size > 2 * room + 4096:
            # sized by the rank's particles, not by this pass's targets (block steps
            # compute a few at a time): reallocated only as the particle number changes
            buf = self._kept = np.empty(room, dtype=np.int32)
        return buf[:need]

    def _neighbour_set(self, owned):
        """Ghost exchange 1 and the cell grid at ``self.cutoff``: (ghosts, grid, srt, where,
        perm), ``srt`` the owned-then-ghost fields (ids aside) in the grid's order, ``where`` the sorted
        rows of the owned particles and ``perm`` the owned rows in sorted order."""
        s = self.store
        try:
            ghosts = self.domain.ghost_import(owned, self.cutoff)
        except ValueError as exc:
            if "periodic length" not in str(exc):
                raise
            # adaptive h widened the cutoff past a period (only one image is tried)
            raise SimulationError(
                f"the neighbour search reaches {self.cutoff:g} at t = {self.time:.6g}, more "
                f"than a periodic length of the box ({exc}): the smoothing lengths have "
                "grown to the box size; enlarge the periodic box (more particles) or lower "
                "kernel.eta") from None
        # (no ghosts, as in a serial run without periodic axes: no copies)
        ext = {key: np.concatenate((owned[key], ghosts[key])) for key in ("position", "ids")} \
            if len(ghosts["position"]) else owned
        try:
            grid = build_cell_grid(ext["position"], ext["ids"], self.cutoff, self.dim,
                                   self.physics.cells_per_cutoff,
                                   self.cell_size if self.physics.adaptive else None)
        except GridTooLarge as exc:
            spacing = exc.extent / max(s.n, 1) ** (1.0 / self.dim)
            raise SimulationError(
                f"kernel.h = {self.scene.kernel.h:g} is far below the mean particle spacing "
                f"{spacing:.3g}: {exc}; set kernel.h to 1-2 particle spacings") from None
        # (the ids only order the grid: no sorted copy of them)
        srt = {key: take_sorted(owned[key], ghosts[key], grid.order) for key in owned
               if key != "ids"}
        inv = np.empty_like(grid.order)
        inv[grid.order] = np.arange(grid.order.size)
        where = inv[: s.n]
        # the owned rows in sorted order (argsort(where), without the sort)
        perm = grid.order[grid.order < s.n]
        return ghosts, grid, srt, where, perm

    def _adaptive_reach(self) -> None:
        """``self.cutoff`` and ``self.cell_size`` of adaptive h, from the last solve's h.

        The cutoff (the ghost margin and the solve's cap) is H_HEADROOM times the
        largest support.  The cells are ADAPTIVE_CELL times the median of all the
        particles' supports k h, rounded up to a quarter octave: a histogram summed
        over the ranks, so every rank gets the same cells whatever the
        decomposition.  They are made larger where the whole set (its bounding box,
        over all ranks) would need more than 8 cells per particle (at least 2^20, at
        most MAX_CELLS).
        """
        s = self.store
        support = self.physics.kernel.support
        counts, extremes = support_histogram(s["smoothing_length"], s["position"], support,
                                             self.dim, CELL_BINS_PER_OCTAVE)
        total = self.domain.sum(counts)
        ext = self.domain.min_each(extremes)  # -max support, min and -max of each axis
        self.cutoff = max(-ext[0], 0.0) * H_HEADROOM
        cell = ADAPTIVE_CELL * median_bin_edge(total, CELL_BINS_PER_OCTAVE)
        span = -ext[2::2] - ext[1::2] + 2.0 * self.cutoff
        budget = min(MAX_CELLS, max(8.0 * total.sum(), 2.0 ** 20))
        while float(np.prod(np.floor(span / cell) + 2.0)) > budget:
            cell *= 2.0
        self.cell_size = cell

    def _h_failure(self, solved, perm, what) -> None:
        """Stop the run naming the first particle whose h solve ended with ``what``."""
        s = self.store
        ph = self.physics
        t = int(np.flatnonzero(solved[4] == what)[0]) if np.any(solved[4] == what) else None
        if t is None:  # another rank's particle: this rank stops with the others
            raise SimulationError("adaptive h: the smoothing-length solve failed on another "
                                  "rank")
        row = int(perm[t])
        where = (f"particle id {s['ids'][row]} at {_fmt(s['position'][row, :self.dim])} "
                 f"(t = {self.time:.6g})")
        if what == OUTGREW:
            raise SimulationError(
                f"adaptive h: {where} needs h > {solved[0][t]:.6g} to hold m (eta/h)^d "
                f"(eta = {ph.eta:g}) inside its support, beyond {WIDEN_MAX} widenings of the "
                f"neighbour search (cutoff now {self.cutoff:.6g}): the particle is isolated; "
                "lower kernel.eta, or check the initial conditions")
        raise SimulationError(
            f"adaptive h: the solve of rho h^d = m eta^d did not converge for {where} in "
            f"{int(solved[5][t])} iterations (h = {solved[0][t]:.6g}, tolerance "
            f"{ph.h_tolerance:g}): raise kernel.h_iterations or kernel.h_tolerance")

    def block_dt_limits(self, rows) -> None:
        """Block steps: ``dt_limit`` of these owned rows, the tightest of
        :meth:`timestep_limits` and dt_max, from their closed state (as :meth:`next_dt`)."""
        s = self.store
        lim = self.timestep_limits(rows)
        if "force" in lim:
            lim["force"][s["fixed"][rows]] = np.inf  # walls do not move (as in next_dt)
        dt = np.full(len(lim["courant"]), self.physics.dt_max)
        for v in lim.values():
            dt = np.minimum(dt, v)
        s["dt_limit"][rows] = dt

    def _block_limits(self, ctx, srt) -> None:
        """Block steps: the computed particles' neighbours' finest level (the limiter's
        input at their next opening)."""
        from psph.blocksteps import finest_neighbour_level

        s = self.store
        s["neighbour_level"][ctx.perm] = finest_neighbour_level(
            ctx.targets, srt["position"], srt["time_level"], self.cutoff, ctx.cell_coord,
            ctx.cell_start, ctx.dims, ctx.offsets)

    def _check_isolated(self) -> None:
        """A particle with no neighbour, or fewer than ``[kernel] min_neighbours``: an error.

        With ``physics.isolated_particles = "ballistic"`` a particle with no
        neighbour at all is let fly; one with some, but too few, still stops
        the run (its density and forces are a handful of noisy pairs).
        """
        s = self.store
        ph = self.physics
        bad = ~(s["density"] > 0.0)
        if bad.any() and not ph.isolated_ballistic:
            i = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"particle id {s['ids'][i]} at {s['position'][i, :self.dim]} has no neighbour "
                f"within the cutoff {self.cutoff:g} (density {s['density'][i]:g}); "
                "increase kernel.h or kernel.cutoff, or set physics.isolated_particles = "
                "'ballistic' for free-edge flows")
        if ph.min_neighbours <= 0:
            return
        few = s["neighbours"] < ph.min_neighbours
        if ph.isolated_ballistic:
            few &= s["neighbours"] > 0
        if few.any():
            i = int(np.flatnonzero(few)[0])
            rank = getattr(self.domain, "rank", 0)
            raise SimulationError(
                f"particle id {s['ids'][i]} at {_fmt(s['position'][i, :self.dim])}"
                + (f" on rank {rank}" if rank else "")
                + f" has {int(s['neighbours'][i])} neighbour(s) within the kernel support "
                f"{self.cutoff:g} at t = {self.time:.6g}, fewer than [kernel] min_neighbours = "
                f"{ph.min_neighbours} ({int(np.count_nonzero(few))} such particle(s)): raise "
                f"kernel.h (now {self.scene.kernel.h:g}) or kernel.cutoff, or lower "
                "kernel.min_neighbours"
                + ("" if ph.isolated_ballistic else
                   "; for free-edge flows set physics.isolated_particles = 'ballistic'"))

    def _check_sampling(self) -> None:
        """The initial layout: a kernel whose density is almost all its own self term is refused.

        A kernel much narrower than the spacing (Gaussian at h = 0.5 dx) keeps
        neighbours inside its support that weigh nothing: rho_i is 96-98 % m_i W(0),
        the pressure gradient vanishes and a Sod shock never leaves the
        diaphragm (L1 0.35; docs/stability.md).  The paper's cubic layout
        (h = dx) has 67 %.  The check runs once, on the initial conditions, and
        not in free-edge scenes (``isolated_particles = "ballistic"``), whose
        sparse particles are part of the flow (a disc's stream, a cloud).
        """
        s = self.store
        k = self.physics.kernel
        ph = self.physics
        if not k.self_term or s.n == 0 or ph.min_neighbours <= 0 or ph.isolated_ballistic:
            return
        h = s["smoothing_length"]
        w0 = float(k.w(np.zeros(1), 1.0)[0]) / h**self.dim
        with np.errstate(divide="ignore", invalid="ignore"):
            share = s["mass"] * w0 / s["density"]
        bad = share > SELF_SHARE_MAX
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"particle id {s['ids'][i]} at {_fmt(s['position'][i, :self.dim])} takes "
                f"{share[i]:.0%} of its density from its own self term (more than "
                f"{SELF_SHARE_MAX:.0%}; {int(np.count_nonzero(bad))} such particle(s)): kernel "
                f"{k.name} with h = {h[i]:g} does not sample its neighbours; raise kernel.h "
                "to at least the particle spacing")

    def next_dt(self) -> float:
        """Global time step: min(C_cour h / v_sig, C_force sqrt(h / |a|), C_u u / |du/dt|,
        the terms' limits (viscous: C_visc h^2 / nu), dt_max)."""
        s = self.store
        ph = self.physics
        dt = ph.dt_max
        if s.n:
            dt = float(integrate.courant_force_energy_dt(
                float(dt), s["smoothing_length"], s["signal_speed"], s["acceleration"],
                s["fixed"], s["internal_energy"], s["du_dt"], ph.courant, ph.force,
                ph.energy))
            for t in self._pass["timestep"][1:]:
                dt = min(dt, t.timestep(s))
        dt = self.domain.min(dt)
        if not math.isfinite(dt) or dt <= 0:
            # inf: nothing limits it; 0 or NaN: a state that ran away (named as for dt_min)
            from psph.guards import timestep_failure
            raise SimulationError(timestep_failure(self, dt))
        if dt < ph.dt_min:
            from psph.guards import timestep_collapse
            raise SimulationError(timestep_collapse(self, dt))
        return dt

    def timestep_limits(self, rows=None) -> dict:
        """Each owned particle's own limits (criterion -> array), from the last force evaluation.

        What individual time steps use: courant C h / v_sig, force
        C sqrt(h / |a|), energy C u / |du/dt|, orbital C sqrt(r^3 / M), viscous
        (each when on).  ``rows``: only those owned rows (default all).
        """
        s = self.store
        ph = self.physics
        sel = slice(None) if rows is None else rows
        h = s["smoothing_length"][sel]
        vs = s["signal_speed"][sel]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = {"courant": np.where(vs > 0, ph.courant * h / vs, np.inf)}
            amag = np.sqrt(np.sum(s["acceleration"][sel] ** 2, axis=1))
            out["force"] = np.where(amag > 0, ph.force * np.sqrt(h / amag), np.inf)
            if ph.energy > 0:
                rate = np.abs(s["du_dt"][sel])
                u = s["internal_energy"][sel]
                out["energy"] = np.where((rate > 0) & (u > 0), ph.energy * u / rate, np.inf)
        gravity = self.term("gravity")
        if gravity is not None and gravity.orbital > 0:
            out["orbital"] = gravity.particle_dt(s["position"][sel])
        visc = self.term("viscosity")
        if visc is not None and getattr(visc, "particle_dt", None) is not None \
                and len(visc.particle_dt) == s.n:
            out["viscous"] = visc.particle_dt[sel].copy()
        return out

    def step(self, dt_limit: float | None = None) -> float:
        """Advance one kick-drift-kick step (block steps: one substep); returns the dt taken."""
        if self.block is not None:
            from psph.blocksteps import substep

            dt = substep(self, dt_limit)
            self.step_count += 1
            self.dt = dt if dt > 0 else self.dt
            return dt
        dt = self.dt if dt_limit is None else min(self.dt, dt_limit)
        integrate.kdk_step(self, dt)
        self.time += dt
        self.step_count += 1
        self.dt = self.next_dt()
        return dt

    # -- diagnostics --------------------------------------------------------
    def totals(self) -> dict:
        """Global mass, energies and momenta (MPI reductions in the domain)."""
        s = self.store
        m = s["mass"]
        v = s["velocity"]
        local = np.array([
            s.n, m.sum(),
            0.5 * np.sum(m * np.sum(v * v, axis=1)),
            np.sum(m * s["internal_energy"]),
            *np.sum(m[:, None] * v, axis=0),
            *np.sum(m[:, None] * np.abs(v), axis=0),
        ])
        gravity = self.term("gravity")
        pot = bound = 0.0
        if gravity is not None and s.n:
            pot = float(np.sum(m * self.potential(s["position"])))
            bound = float(np.count_nonzero(gravity.bound(s["position"], v)))
        local = np.concatenate((local, [pot, bound]))
        g = self.domain.sum(local)
        out = {"n": int(g[0]), "mass": g[1], "kinetic": g[2], "thermal": g[3],
               "potential": g[10], "bound": int(round(g[11]))}
        out["total"] = out["kinetic"] + out["thermal"] + out["potential"]
        out["momentum"] = g[4:7] + self.wall_impulse
        out["momentum_gas"] = g[4:7]
        out["momentum_scale"] = g[7:10]
        return out

