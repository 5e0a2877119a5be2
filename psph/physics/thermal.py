"""Disc thermodynamics: the locally isothermal equation of state and beta cooling.

Both act on the specific internal energy u in the kicks of the leapfrog, in
place of the plain u += (du/dt) tau, and both relax u towards a set profile
u_eq(x) (docs/disc.md, "Thermodynamics"):

* ``[eos] type = "locally_isothermal"``: u = u_eq(x) at every kick and
  prediction, p = (gamma - 1) rho u = c_s(x)^2 rho, and the sound speed is the
  isothermal c_s (not sqrt(gamma) c_s);
* ``[cooling] kind = "beta"``: an ideal gas with du/dt = H - (u - u_eq) / t_c,
  t_c = beta / Omega_K(x), H the heating of the hydro and viscosity terms.

The profile: the isothermal sound speed

    c_s(x)^2 = c_0^2 (Phi(x) / Phi_0)^(2 q),   Phi(x) = M1 / R1 [+ M2 / R2],

with R the cylindrical distance (x-y) to each star, c_0 = (H/R)_0 sqrt(M1 / r0)
the sound speed of a disc of aspect ratio ``aspect_ratio`` at R1 = r0 about the
primary, and Phi_0 = M1 / r0.  About the primary alone (``centre =
"primary"``) this is c_s = c_0 (R1 / r0)^-q (q = 3/8: T proportional to
R^-3/4, the standard disc's profile); ``centre = "binary"`` takes both stars'
distances, so that the profile follows each star near it (with q = 1/2, c_s^2
is proportional to M1/R1 + M2/R2, the form of Farris et al. 2014).  u and c_s
are related by psph's temperature convention k T / m_p = (gamma - 1) u (mean
molecular weight 1; docs/disc.md): u_eq = c_s^2 / (gamma - 1).

Integration (beta cooling), per kick of length tau and per particle: the
linear equation du/dt = a u + s with

    a = -1 / t_c + min(H, 0) / u_0,   s = u_eq / t_c + max(H, 0),

(heating taken as a constant source, cooling by the hydro -- adiabatic
expansion -- as proportional to u) solved exactly, u = u_inf + (u_0 - u_inf)
exp(a tau), u_inf = -s / a.  u stays positive and between u_0 and u_inf for
any beta > 0 and any tau, so cooling never limits the time step; as beta -> 0,
u -> u_eq(x) to the last bit, the locally isothermal equation of state.

Energy: what a kick removes beyond the heating, m (u_0 + H tau - u), is the
*radiated* energy (``sim.counters["radiated_energy"]``, summed over the ranks
once per step), an open-system channel of the monitor beside accretion and
ejection, so the budget still closes.
"""
from __future__ import annotations

import math

import numpy as np

from psph.physics.terms import Term

#: cylindrical distances below this fraction of r0 are taken as it (the profile and
#: Omega_K are singular on a star's axis; the accretion sphere removes gas well outside)
R_FLOOR = 1.0e-3


class TemperatureProfile:
    """u_eq(x) and Omega_K(x) of a disc about the primary (optionally both stars).

    Parameters
    ----------
    m1, m2 : float
        The stars' masses in code units (G = 1); the primary sits at the origin,
        the secondary (m2 > 0 with ``binary``) at (1, 0, 0).
    aspect_ratio, r0, q : float
        H/R at R1 = r0 about the primary, the radius, and the power of c_s ~ R^-q.
    gamma : float
        The scene's gamma (u = c_s^2 / (gamma - 1)).
    binary : bool
        The binary form (both stars' distances).
    zero : bool
        u_eq = 0 (Gammie's cooling); Omega_K stays the profile's.
    """

    def __init__(self, m1, m2, aspect_ratio, r0, q, gamma, binary=False, zero=False):
        self.m1, self.m2 = float(m1), float(m2) if binary else 0.0
        self.r0, self.q = float(r0), float(q)
        self.binary, self.zero = bool(binary), bool(zero)
        self.gamma = float(gamma)
        self.cs0_sq = float(aspect_ratio) ** 2 * self.m1 / self.r0
        self.phi0 = self.m1 / self.r0
        self.r_floor = R_FLOOR * self.r0

    @classmethod
    def from_section(cls, scene, sec, zero=False) -> "TemperatureProfile":
        """The profile of a scene section with keys aspect_ratio, r0, q, centre."""
        m1, m2 = central_masses(scene)
        return cls(m1, m2, sec["aspect_ratio"], sec["r0"], sec["q"], scene.eos.gamma,
                   sec["centre"] == "binary", zero)

    def _radii(self, pos):
        x, y = pos[:, 0], pos[:, 1]
        r1 = np.maximum(np.sqrt(x * x + y * y), self.r_floor)
        if not self.m2:
            return r1, None
        dx = x - 1.0
        return r1, np.maximum(np.sqrt(dx * dx + y * y), self.r_floor)

    def sound_speed_sq(self, pos) -> np.ndarray:
        """The isothermal c_s^2 of the profile at ``pos``."""
        r1, r2 = self._radii(pos)
        phi = self.m1 / r1 if r2 is None else self.m1 / r1 + self.m2 / r2
        return self.cs0_sq * (phi / self.phi0) ** (2.0 * self.q)

    def u_eq(self, pos) -> np.ndarray:
        if self.zero:
            return np.zeros(len(pos))
        return self.sound_speed_sq(pos) / (self.gamma - 1.0)

    def omega(self, pos) -> np.ndarray:
        """Keplerian angular velocity sqrt(M1 / R1^3 [+ M2 / R2^3])."""
        r1, r2 = self._radii(pos)
        w2 = self.m1 / r1 ** 3 if r2 is None else self.m1 / r1 ** 3 + self.m2 / r2 ** 3
        return np.sqrt(w2)


def central_masses(scene):
    """(M1, M2) in code units: the binary's, a point mass and 0, or an error."""
    g = scene.gravity
    if g.kind == "binary":
        m1 = g.m1 / (g.m1 + g.m2)
        return m1, 1.0 - m1
    if g.kind == "point_mass":
        return g.mass, 0.0
    raise ValueError("a temperature profile needs [gravity] kind = 'binary' or 'point_mass'")


def relax(u0, heating, u_eq, omega, beta, tau):
    """Exact solution after ``tau`` of du/dt = a u + s (module docstring); beta = 0:
    u_eq itself (the locally isothermal limit)."""
    if beta == 0.0:
        return u_eq.copy()
    t_c = beta / omega
    with np.errstate(divide="ignore", invalid="ignore"):
        loss = np.where((heating < 0.0) & (u0 > 0.0), heating / u0, 0.0)
    # a = -d / t_c, u_inf = -s / a, written so that t_c -> 0 gives u_eq to the bit
    d = 1.0 - loss * t_c
    u_inf = (u_eq + np.maximum(heating, 0.0) * t_c) / d
    return u_inf + (u0 - u_inf) * np.exp(-(d / t_c) * tau)


class Thermal(Term):
    """The locally isothermal equation of state (beta = 0) or beta cooling (beta > 0).

    The integrator calls :meth:`kick` in place of u += (du/dt) tau and
    :meth:`predict` for the internal energy of the force evaluation.
    """

    name = "thermal"
    passes = ("kick",)
    #: the hydro and viscosity heating H of the last force evaluation
    fields = ("heating",)

    def __init__(self, profile: TemperatureProfile, beta: float):
        super().__init__()
        self.profile = profile
        self.beta = float(beta)
        #: this rank's radiated energy of the current step, summed at its end
        self._radiated = 0.0
        #: (n, u_eq, Omega) at the drifted positions, from :meth:`predict`: the step's
        #: closing kick is at the same positions and rows, so it takes them
        self._at_drifted = None

    @property
    def isothermal(self) -> bool:
        return self.beta == 0.0

    @classmethod
    def from_scene(cls, scene) -> "Thermal | None":
        if scene.eos.type == "locally_isothermal":
            return cls(TemperatureProfile.from_section(scene, scene.eos), 0.0)
        c = scene.cooling
        if c.kind == "beta":
            return cls(TemperatureProfile.from_section(scene, c, zero=c.target == "zero"),
                       c.beta)
        return None

    def _profile_at(self, pos):
        """(u_eq, Omega) at ``pos`` (Omega only with cooling)."""
        return self.profile.u_eq(pos), self.profile.omega(pos) if self.beta else None

    def _advance(self, s, u0, tau, at=None):
        u_eq, omega = self._profile_at(s["position"]) if at is None else at
        heat = s["heating"]
        return relax(u0, heat, u_eq, omega, self.beta, tau), heat

    def kick(self, sim, tau, last: bool) -> None:
        """u of every moving particle after a half kick of ``tau``; ``last``: the step's
        second half kick, which sums the step's radiated energy over the ranks."""
        self.count("kick")
        s = sim.store
        at, self._at_drifted = self._at_drifted, None
        if at is not None and (not last or at[0] != s.n):
            at = None
        if s.n:
            u0 = s["internal_energy"]
            u, heat = self._advance(s, u0, tau, None if at is None else at[1:])
            move = ~s["fixed"]
            if not move.all():
                u = np.where(move, u, u0)
                heat = np.where(move, heat, 0.0)
            self._radiated += float(np.sum(s["mass"] * (u0 + heat * tau - u)))
            s["internal_energy"] = u
        if last:
            c = sim.counters
            c["radiated_energy"] = float(c.get("radiated_energy", 0.0)) + \
                float(sim.domain.sum(np.array([self._radiated]))[0])
            self._radiated = 0.0

    def predict(self, sim, tau) -> np.ndarray:
        """The internal energy at the end of the step for the force evaluation (the
        positions are the new ones); nothing is counted."""
        s = sim.store
        if not s.n:
            return s["internal_energy"].copy()
        at = self._profile_at(s["position"])
        self._at_drifted = (s.n,) + at
        u, _ = self._advance(s, s["internal_energy"], tau, at)
        return np.where(s["fixed"], s["internal_energy"], u)

    def initial(self, sim) -> None:
        """A new run: the locally isothermal gas starts on its profile."""
        s = sim.store
        if self.isothermal and s.n:
            s["internal_energy"] = self.profile.u_eq(s["position"])

    def injected_u(self, pos, u_default):
        """The internal energy new particles get at ``pos`` (the profile's when isothermal)."""
        return self.profile.u_eq(pos) if self.isothermal else np.full(len(pos), u_default)


def keplerian_aspect(profile: TemperatureProfile, radius: float) -> float:
    """H/R = c_s / v_K of the profile at ``radius`` on the primary's x axis (for docs
    and the run banner)."""
    p = np.array([[radius, 0.0, 0.0]])
    cs = math.sqrt(float(profile.sound_speed_sq(p)[0]))
    return cs / math.sqrt(profile.m1 / radius)
