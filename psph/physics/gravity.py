"""External gravity: a close binary in its corotating frame, or a point mass.

Binary (docs/architecture.md section 3, paper section 6.1): code units G (M1 + M2) = 1,
separation 1, frame corotating with Omega = z (period 2 pi), centred on the
primary; the secondary sits at r2 = (1, 0, 0).  The acceleration of the gas
(eq. 2) is

    a = -M1 r/|r|^3 - M2 (r - r2)/|r - r2|^3 - M2 r2   (frame term: the primary's
        - 2 Omega x v - Omega x (Omega x r)               acceleration towards M2)

The frame and centrifugal terms together are the centrifugal acceleration
about the centre of mass x_cm = M2, (x - x_cm, y, 0), which is how it is
evaluated (one rounding less, and a(L1) = 0 to the last bit for M1 = M2).
The conservative part derives from

    Phi_eff = -M1/|r| - M2/|r - r2| - ((x - x_cm)^2 + y^2) / 2,

so v^2/2 + Phi_eff (the Jacobi constant) is conserved by a ballistic
particle: the Coriolis term -2 Omega x v does no work.  It is velocity
dependent and is applied inside the kicks (:mod:`psph.integrate`), not here.

Point mass: a = -M r/|r|^3 about the origin, Phi = -M/|r|, inertial frame
(the ring test of the paper's B4).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from psph.physics.terms import Term


@njit(cache=True, error_model="numpy")
def _binary_accel(pos, m1, m2, out_acc, out_phi):
    """Add the conservative binary acceleration to out_acc; write Phi_eff to out_phi."""
    xcm = m2
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        r2 = x * x + y * y + z * z
        r = math.sqrt(r2)
        dx2 = x - 1.0
        s2 = dx2 * dx2 + y * y + z * z
        s = math.sqrt(s2)
        g1 = m1 / (r2 * r)
        g2 = m2 / (s2 * s)
        out_acc[i, 0] += -g1 * x - g2 * dx2 + (x - xcm)
        out_acc[i, 1] += -g1 * y - g2 * y + y
        out_acc[i, 2] += -g1 * z - g2 * z
        out_phi[i] = -m1 / r - m2 / s - 0.5 * ((x - xcm) * (x - xcm) + y * y)


@njit(cache=True, error_model="numpy")
def _point_accel(pos, mass, out_acc, out_phi):
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        r2 = x * x + y * y + z * z
        r = math.sqrt(r2)
        g = mass / (r2 * r)
        out_acc[i, 0] -= g * x
        out_acc[i, 1] -= g * y
        out_acc[i, 2] -= g * z
        out_phi[i] = -mass / r


def roche_potential(pos, m1: float) -> np.ndarray:
    """Phi_eff at (n, 3) positions for a primary of mass m1 (code units, M1 + M2 = 1)."""
    pos = np.ascontiguousarray(pos, dtype=float).reshape(-1, 3)
    acc = np.zeros_like(pos)
    phi = np.empty(len(pos))
    _binary_accel(pos, float(m1), 1.0 - float(m1), acc, phi)
    return phi


def lagrange_l1(m1: float) -> float:
    """x of the inner Lagrangian point L1 (between the primary at 0 and the secondary at 1)."""
    from scipy.optimize import brentq  # on first use: 0.3 s of CPU to import, disc scenes only

    m2 = 1.0 - m1

    def ax(x):
        return -m1 / x ** 2 + m2 / (1.0 - x) ** 2 + (x - m2)

    return brentq(ax, 1e-9, 1.0 - 1e-9, xtol=1e-15, rtol=4 * np.finfo(float).eps)


def orbital_timestep(pos, centre, mass, fraction) -> float:
    """min over particles of fraction sqrt(r^3 / M): a fixed part of the local dynamical time."""
    if not len(pos) or fraction <= 0:
        return math.inf
    d = pos - np.asarray(centre)
    r2 = np.sum(d * d, axis=1)
    return float(fraction * np.sqrt(np.min(r2) ** 1.5 / mass))


class _Gravity(Term):
    """What the gravity terms share: the orbital time-step limit about their masses."""

    name = "gravity"
    passes = ("external", "potential", "timestep")
    #: ((centre, mass), ...) of the attracting masses, set by each subclass
    centres = ()
    orbital = 0.0

    def particle_dt(self, pos) -> np.ndarray:
        """Each particle's orbital limit orbital sqrt(r^3 / M), the tightest over the masses."""
        out = np.full(len(pos), math.inf)
        if self.orbital > 0:
            for c, m in self.centres:
                r2 = np.sum((pos - np.asarray(c)) ** 2, axis=1)
                out = np.minimum(out, self.orbital * np.sqrt(r2 ** 1.5 / m))
        return out

    def timestep(self, store) -> float:
        self.count("timestep")
        return min((orbital_timestep(store["position"], c, m, self.orbital)
                    for c, m in self.centres), default=math.inf)


class BinaryGravity(_Gravity):
    """Both stars, frame and centrifugal terms (Coriolis: in the kicks); ``[gravity] kind = "binary"``.

    ``orbital`` > 0 adds the limit dt <= orbital sqrt(r^3 / M) about each star:
    leapfrog's energy error on an orbit plunging towards a star goes as
    (dt / t_dyn)^2, and the force limit C sqrt(h / |a|) lets dt / t_dyn grow
    as sqrt(h / r) inside r = h.
    """

    #: angular velocity of the frame (about z), read by the integrator's kicks
    frame_rotation = 1.0

    def __init__(self, m1: float, orbital: float = 0.0):
        super().__init__()
        self.orbital = float(orbital)
        self.m1 = float(m1)
        self.m2 = 1.0 - self.m1
        self.centres = (((0.0, 0.0, 0.0), self.m1), ((1.0, 0.0, 0.0), self.m2))
        self.x_l1 = lagrange_l1(self.m1)
        self.phi_l1 = float(roche_potential(np.array([[self.x_l1, 0.0, 0.0]]), self.m1)[0])

    def external(self, sim, pos, acc) -> np.ndarray:
        self.count("external")
        phi = np.empty(len(pos))
        _binary_accel(np.ascontiguousarray(pos), self.m1, self.m2, acc, phi)
        return phi

    def potential(self, pos) -> np.ndarray:
        self.count("potential")
        return roche_potential(pos, self.m1)

    def bound(self, pos, vel) -> np.ndarray:
        """Particles whose mechanical Jacobi energy v^2/2 + Phi_eff lies below Phi_eff(L1)."""
        return 0.5 * np.sum(vel * vel, axis=1) + roche_potential(pos, self.m1) < self.phi_l1


class PointMassGravity(_Gravity):
    """A point mass at the origin, inertial frame; ``[gravity] kind = "point_mass"``."""

    frame_rotation = 0.0

    def __init__(self, mass: float, orbital: float = 0.0):
        super().__init__()
        self.mass = float(mass)
        self.orbital = float(orbital)
        self.centres = (((0.0, 0.0, 0.0), self.mass),)

    def _eval(self, pos, acc):
        phi = np.empty(len(pos))
        _point_accel(np.ascontiguousarray(pos, dtype=float), self.mass, acc, phi)
        return phi

    def external(self, sim, pos, acc) -> np.ndarray:
        self.count("external")
        return self._eval(pos, acc)

    def potential(self, pos) -> np.ndarray:
        self.count("potential")
        return self._eval(pos, np.zeros((len(pos), 3)))

    def bound(self, pos, vel) -> np.ndarray:
        return 0.5 * np.sum(vel * vel, axis=1) + self.potential(pos) < 0.0
