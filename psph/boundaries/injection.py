"""The cone of injectors at L1 (paper section 6.1 b).

Injectors are fixed points filling a cone with its vertex at L1, its axis
towards the primary (-x), full aperture ``aperture`` (57 degrees in the
paper), ``length`` long (code units; the paper's 10 h = 0.05 at h = 5e-3), on
a lattice of ``spacing`` h: layers at (k + 1/2) spacing from L1, each a square
grid of the same spacing clipped to the cone's cross-section (a line in 2D).
At a fixed length the number of injectors scales as h^-3, the paper's
section 7 rule, and the particle mass rho_L1 (spacing h)^3 as h^3, so the
mass transfer rate does not depend on h.

An injector emits a new particle whenever no particle lies within ``h_min``
(in units of the spacing) of it: at L1's density, with velocity ``velocity``
radial from L1, and the internal energy of ``temperature``.

Bitwise on any rank count: every rank flags the injectors its own particles
occupy, one global sum tells every rank which injectors are free, and the rank
whose box owns an injector's position adds its particle.  The id of the
particle from injector k at injection event e is id_base + e n_injectors + k,
with e a global counter kept in ``sim.counters`` (and so in checkpoints).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from psph.physics.gravity import lagrange_l1
from psph.physics.terms import Term


def cone_points(apex, aperture_deg: float, length: float, spacing: float, dim: int) -> np.ndarray:
    """Lattice points of spacing ``spacing`` inside the cone from ``apex`` along -x."""
    tan_half = math.tan(math.radians(aperture_deg) / 2.0)
    pts = []
    nlayer = max(int(math.floor(length / spacing + 1e-9)), 1)
    for k in range(nlayer):
        a = (k + 0.5) * spacing
        rad = a * tan_half
        m = int(math.floor(rad / spacing + 1e-9))
        rng = range(-m, m + 1)
        for j in (rng if dim >= 3 else [0]):
            for i in (rng if dim >= 2 else [0]):
                y, z = i * spacing, j * spacing
                if y * y + z * z <= rad * rad * (1 + 1e-12):
                    pts.append((apex[0] - a, apex[1] + y, apex[2] + z))
    return np.array(pts, dtype=float).reshape(-1, 3)


@njit(cache=True)
def rows_in_box(pos, lo, hi):
    """The rows of ``pos`` inside the box [lo, hi] (ascending) and their number."""
    near = np.empty(pos.shape[0], dtype=np.int64)
    m = 0
    for p in range(pos.shape[0]):
        x = pos[p, 0]
        y = pos[p, 1]
        z = pos[p, 2]
        if x < lo[0] or x > hi[0] or y < lo[1] or y > hi[1] or z < lo[2] or z > hi[2]:
            continue
        near[m] = p
        m += 1
    return near, m


@njit(cache=True)
def first_occupant(pos, near, m, inj, k, r2max):
    """The first of the rows ``near[:m]``, newest (last) first, closer to injector k than
    sqrt(r2max); -1 if none."""
    for q in range(m - 1, -1, -1):
        p = near[q]
        dx = pos[p, 0] - inj[k, 0]
        dy = pos[p, 1] - inj[k, 1]
        dz = pos[p, 2] - inj[k, 2]
        if dx * dx + dy * dy + dz * dz < r2max:
            return p
    return -1


@njit(cache=True)
def occupied_injectors(pos, inj, radius, lo, hi):
    """1.0 for each injector with a particle of ``pos`` closer than ``radius``, else 0.0."""
    out = np.zeros(inj.shape[0])
    r2max = radius * radius
    # the particles inside the injectors' box, then each injector's search stops at its
    # first occupant (most injectors are occupied most of the time), searching from the
    # last rows (the newest particles, injected there, come last)
    near, m = rows_in_box(pos, lo, hi)
    for k in range(inj.shape[0]):
        if first_occupant(pos, near, m, inj, k, r2max) >= 0:
            out[k] = 1.0
    return out


@njit(cache=True)
def occupied_injectors_hinted(pos, ids, inj, radius, lo, hi, hint):
    """:func:`occupied_injectors`, trying first each injector's last occupant.

    ``hint[k]`` is the id of a particle found within ``radius`` of injector k at the
    last call (-1: none), updated here.  The hint only shortens the search: a particle
    within the radius occupies the injector whoever it is, and without one the search
    is :func:`occupied_injectors`' own, so the result is the same.  The rows are
    looked up by a binary search of ``ids`` (ascending in a store); where they are
    not, the lookup misses and the search runs.
    """
    n = pos.shape[0]
    out = np.zeros(inj.shape[0])
    r2max = radius * radius
    near, m = rows_in_box(pos, lo, hi)
    for k in range(inj.shape[0]):
        h = hint[k]
        if h >= 0:
            p = np.searchsorted(ids, h)
            if p < n and ids[p] == h:
                dx = pos[p, 0] - inj[k, 0]
                dy = pos[p, 1] - inj[k, 1]
                dz = pos[p, 2] - inj[k, 2]
                if dx * dx + dy * dy + dz * dz < r2max:
                    out[k] = 1.0
                    continue
        hint[k] = -1
        p = first_occupant(pos, near, m, inj, k, r2max)
        if p >= 0:
            out[k] = 1.0
            hint[k] = ids[p]
    return out


def _scene_inputs(scene):
    """([injection], the binary's units, h, the particle spacing) of a scene."""
    from psph.units import BinaryUnits

    inj = scene.injection
    return inj, BinaryUnits.from_scene(scene), scene.kernel.h, inj.spacing * scene.kernel.h


def _thermal_u(sim, pos, u_default):
    """The internal energy of new particles at ``pos``: the scene's injection
    temperature, or the locally isothermal profile's."""
    th = getattr(sim, "thermal", None)
    return th.injected_u(pos, u_default) if th is not None else np.full(len(pos), u_default)


class Injection(Term):
    """``[injection] enabled = true``: the L1 cone of injectors."""

    name = "injection"
    passes = ("boundary",)

    def __init__(self, points, velocity_vectors, mass, u, h, h_min):
        super().__init__()
        self.points = np.ascontiguousarray(points, dtype=float)
        self.velocities = np.ascontiguousarray(velocity_vectors, dtype=float)
        self.mass = float(mass)
        self.u = float(u)
        self.h = float(h)
        self.h_min = float(h_min)
        self._lo = self.points.min(axis=0) - self.h_min
        self._hi = self.points.max(axis=0) + self.h_min
        #: per injector, the id of the particle last found occupying it (a search
        #: shortcut only: occupied_injectors_hinted)
        self._occupant = np.full(len(self.points), -1, dtype=np.int64)

    @property
    def n_injectors(self) -> int:
        return len(self.points)

    @classmethod
    def from_scene(cls, scene):
        inj, units, h, spacing = _scene_inputs(scene)
        x_l1 = lagrange_l1(units.primary_mass)
        apex = np.array([x_l1, 0.0, 0.0])
        pts = cone_points(apex, inj.aperture, inj.length, spacing, scene.dim)
        d = pts - apex
        d /= np.linalg.norm(d, axis=1)[:, None]
        vel = units.speed_code(inj.velocity) * d
        # rho_L1 is the density unit: m = rho_L1 (spacing h)^3, in 2D and 1D per area / length
        mass = spacing ** scene.dim
        return cls(pts, vel, mass, units.u_code(inj.temperature), h, inj.h_min * spacing)

    def boundary(self, sim, dt_half: float) -> None:
        """Fill every free injector (one event per step with at least one free)."""
        self.count("boundary")
        s = sim.store
        occ = occupied_injectors_hinted(np.ascontiguousarray(s["position"]), s["ids"],
                                        self.points, self.h_min, self._lo, self._hi,
                                        self._occupant)
        free = sim.domain.sum(occ) == 0.0
        nfree = int(free.sum())
        if not nfree:
            return
        c = sim.counters
        event = int(c.get("injection_events", 0))
        base = int(c.get("id_base", 0))
        k = np.flatnonzero(free)
        mine = sim.domain.owns(self.points[k])
        km = k[mine]
        u = _thermal_u(sim, self.points[k], self.u)
        s.append({
            "position": self.points[km], "velocity": self.velocities[km],
            "mass": np.full(km.size, self.mass), "internal_energy": u[mine],
            "smoothing_length": np.full(km.size, self.h),
            "ids": base + event * self.n_injectors + km.astype(np.int64),
        })
        v2 = np.sum(self.velocities[k] ** 2, axis=1)
        e = self.mass * (0.5 * v2 + u + sim.potential(self.points[k]))
        c["injection_events"] = event + 1
        c["injected_count"] = int(c.get("injected_count", 0)) + nfree
        c["injected_mass"] = float(c.get("injected_mass", 0.0)) + self.mass * nfree
        c["injected_energy"] = float(c.get("injected_energy", 0.0)) + float(e.sum())


#: the golden angle: consecutive points of a sunflower pattern turn by it
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def gaussian_layer(n: int, width: float, turn: float) -> np.ndarray:
    """n points (u, v) across a stream whose number density falls off as a Gaussian of
    standard deviation ``width``: a sunflower pattern, point i at the radius that holds
    (i + 1/2) / n of a 2D Gaussian's mass and the angle i golden angles + ``turn``.
    The points keep apart (no close pair, unlike random draws, which GASPHER's
    singular gradient would not survive)."""
    i = np.arange(n) + 0.5
    r = width * np.sqrt(-2.0 * np.log1p(-i / n))
    phi = (np.arange(n) * GOLDEN_ANGLE + turn) % (2.0 * math.pi)
    return np.column_stack((r * np.cos(phi), r * np.sin(phi)))


class RateInjection(Term):
    """``[injection] mode = "rate"``: a stream from L1 at a set mass-transfer rate.

    Particle k (k = 0, 1, ...), of mass m = rho_L1 (spacing h)^3, leaves L1 at
    t_k = (k + 1/2) m / Mdot (Mdot in code units), so the injected mass is
    Mdot t to half a particle, with speed ``velocity`` along the stream's axis
    (-x, turned by ``stream_angle`` in the orbital plane).  The particles come
    in layers of n_layer: a layer is a sunflower pattern across the axis whose
    density falls off as a Gaussian of standard deviation ``stream_width``
    (:func:`gaussian_layer`; in 2D a line of Gaussian quantiles), turned by one
    golden angle per layer; particle k takes point k mod n_layer of layer
    k // n_layer and appears ``offset`` spacings downstream of L1, moved on
    along the axis by the time since t_k.  n_layer
    is chosen so that the layers lie as far apart along the axis as the
    particles at the stream's centre lie across it.  Positions and ids
    (id_base + k for the k-th particle) depend on k alone: the same on any
    rank count, whatever the time steps; the rank whose box owns a position
    adds that particle.
    """

    name = "injection"
    passes = ("boundary",)

    def __init__(self, mass, rate, speed, u, h, width, angle_deg, offset, m1, dim):
        super().__init__()
        self.mass = float(mass)
        self.rate = float(rate)
        self.speed = float(speed)
        self.u = float(u)
        self.h = float(h)
        self.width = float(width)
        self.offset = float(offset)
        self.m1 = float(m1)
        self.dim = int(dim)
        a = math.radians(angle_deg)
        self.axis = np.array([-math.cos(a), math.sin(a), 0.0])
        self.normal = np.array([math.sin(a), math.cos(a), 0.0])  # in the plane, across
        self.x_l1 = lagrange_l1(self.m1)
        self.n_layer = self.layer_size(mass, rate, speed, width, dim)
        self.spacing_t = self.mass / self.rate   # time between two particles

    @staticmethod
    def layer_size(mass, rate, speed, width, dim) -> int:
        """Particles per layer: the layer spacing along the axis, speed n m / rate, equal
        to the spacing at the layer's centre, width sqrt(2 pi / n) (3D) or width
        sqrt(2 pi) / n (2D)."""
        k = width * math.sqrt(2.0 * math.pi) * rate / (speed * mass) if speed > 0 else 1.0
        n = k ** (2.0 / 3.0) if dim == 3 else math.sqrt(k)
        return max(int(round(n)), 1)

    @classmethod
    def from_scene(cls, scene):
        inj, units, h, spacing = _scene_inputs(scene)
        rate = inj.mass_rate / units.mass_rate
        return cls(spacing ** scene.dim, rate, units.speed_code(inj.velocity),
                   units.u_code(inj.temperature), h, inj.stream_width, inj.stream_angle,
                   inj.offset * spacing, units.primary_mass, scene.dim)

    def emitted_by(self, t: float) -> int:
        """How many particles have left L1 by time t (t_k <= t)."""
        return max(int(math.floor(t / self.spacing_t + 0.5)), 0)

    def positions(self, first: int, stop: int, t: float) -> np.ndarray:
        """Where particles first..stop-1 are at time t: particle k is point k mod n_layer
        of layer k // n_layer, left L1 at t_k = (k + 1/2) m / Mdot."""
        k = np.arange(first, stop)
        along = self.offset + self.speed * np.maximum(t - (k + 0.5) * self.spacing_t, 0.0)
        pts = np.array([self.x_l1, 0.0, 0.0]) + along[:, None] * self.axis
        layer, slot = np.divmod(k, self.n_layer)
        if self.dim == 3:
            for L in np.unique(layer):
                rows = layer == L
                uv = gaussian_layer(self.n_layer, self.width, L * GOLDEN_ANGLE)[slot[rows]]
                pts[rows] += uv[:, :1] * self.normal + uv[:, 1:] * np.array([0.0, 0.0, 1.0])
        else:
            from scipy.special import ndtri

            q = ndtri((np.arange(self.n_layer) + 0.5) / self.n_layer) * self.width
            pts += q[slot][:, None] * self.normal
        return pts

    def boundary(self, sim, dt_half: float) -> None:
        """Add the particles that left L1 by the end of this step."""
        self.count("boundary")
        c = sim.counters
        done = int(c.get("injected_count", 0))
        t_now = sim.time + 2.0 * dt_half   # the drifted positions' time
        stop = self.emitted_by(t_now)
        if stop <= done:
            return
        pts = self.positions(done, stop, t_now)
        vel = np.tile(self.speed * self.axis, (len(pts), 1))
        u = _thermal_u(sim, pts, self.u)
        mine = sim.domain.owns(pts)
        ids = int(c.get("id_base", 0)) + np.arange(done, stop, dtype=np.int64)
        sim.store.append({
            "position": pts[mine], "velocity": vel[mine],
            "mass": np.full(int(mine.sum()), self.mass), "internal_energy": u[mine],
            "smoothing_length": np.full(int(mine.sum()), self.h), "ids": ids[mine]})
        e = self.mass * (0.5 * self.speed ** 2 + u + sim.potential(pts))
        c["injection_events"] = int(c.get("injection_events", 0)) + 1
        c["injected_count"] = stop
        c["injected_mass"] = float(c.get("injected_mass", 0.0)) + self.mass * len(pts)
        c["injected_energy"] = float(c.get("injected_energy", 0.0)) + float(e.sum())
