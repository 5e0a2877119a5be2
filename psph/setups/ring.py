"""A Keplerian ring spreading under viscosity (paper App. B4), 2D.

The particles sample the exact surface density Sigma(r, tau0) of eq. B1
(:func:`psph.analysis.ring.ring_sigma`): radii by inverse CDF of
2 pi r Sigma(r, tau0) on a fine grid over the radii where Sigma exceeds
``edge_fraction`` of its peak, angles uniform, both from
``numpy.random.default_rng(seed)`` (every rank draws the same set).  All
particles have the mass ring_mass / n and move on circular Keplerian orbits
about the central mass at the origin, v = sqrt(M / r) counter-clockwise
(G = 1), as in the paper; they carry none of the exact solution's radial
velocity (psph.analysis.ring.ring_radial_velocity), which the viscous
torques must build up over about an epicyclic time 1/Omega.  The box is the
square [-R, R]^2, R = box_margin * r_out, with free edges (no periodic axis).

The gas is isothermal: psph's isothermal EOS takes its sound speed from
``[eos] sound_speed``; the internal energy is set to sound_speed^2 only so
that a snapshot records it.  ``nu`` is the viscosity that relates time and
tau (tau = tau0 + 12 nu t / r0^2); it must agree with the scene's
``[physics] nu`` when that is a constant viscosity.
"""
from __future__ import annotations

import math

import numpy as np

from psph.analysis.ring import ring_sigma, ring_window
from psph.scene import NUMBER, Key, in_range, non_negative, positive

SCHEMA = {
    "n": Key(int, 40000, positive, doc="number of particles"),
    "r0": Key(NUMBER, 1.0, positive, doc="radius of the tau = 0 delta ring"),
    "tau0": Key(NUMBER, 0.018, positive, doc="tau = 12 nu t / r0^2 of the initial profile"),
    "nu": Key(NUMBER, 0.0045, positive,
              doc="kinematic viscosity relating t and tau (paper: nu = c_s h)"),
    "ring_mass": Key(NUMBER, 1.0e-10, positive,
                     doc="total gas mass (paper: 40000 particles of 2.5e-15)"),
    "central_mass": Key(NUMBER, 1.0, positive, doc="point mass at the origin (G = 1)"),
    "sound_speed": Key(NUMBER, 0.05, positive, doc="isothermal sound speed; u = sound_speed^2"),
    "edge_fraction": Key(NUMBER, 1e-4, in_range(0.0, 0.5, lo_open=True),
                         doc="sample radii where Sigma(r, tau0) > edge_fraction * peak"),
    "box_margin": Key(NUMBER, 1.25, in_range(1.0, 100.0, lo_open=True),
                      doc="box half-width in units of the outer sampling radius"),
    "seed": Key(int, 1, non_negative),
}

# Points of the inverse-CDF grid: the piecewise-linear inverse CDF has a
# relative density error of about (r_out - r_in) / (_CDF_GRID s) ~ 1e-4 for
# the tau0 = 0.018 ring (s = r0 sqrt(tau0 / 2) its width).
_CDF_GRID = 1 << 16


def _close(a, b):
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def check(d: dict):
    s = d["setup"]
    if d["scene"]["dimension"] != 2:
        return (f"kind 'ring' is two-dimensional: set [scene] dimension = 2 "
                f"(got {d['scene']['dimension']})")
    if d["boundaries"]["periodic"]:
        return (f"kind 'ring' has free edges: [boundaries] periodic must be empty "
                f"(got {d['boundaries']['periodic']!r})")
    eos = d["eos"]
    if eos["type"] == "isothermal" and not _close(eos["sound_speed"], s["sound_speed"]):
        return (f"sound_speed = {s['sound_speed']} differs from [eos] sound_speed = "
                f"{eos['sound_speed']}: set them equal")
    phys = d["physics"]
    if phys.get("viscosity") == "constant" and "nu" in phys and not _close(phys["nu"], s["nu"]):
        return (f"nu = {s['nu']} (which turns time into tau) differs from the simulated "
                f"[physics] nu = {phys['nu']}: set them equal")
    grav = d.get("gravity") or {}
    if grav.get("kind") == "point_mass" and "mass" in grav and \
            not _close(grav["mass"], s["central_mass"]):
        return (f"central_mass = {s['central_mass']} (the Keplerian velocities) differs "
                f"from [gravity] mass = {grav['mass']}: set them equal")
    return None


def sample_radii(u, tau, r0, edge_fraction):
    """Radii whose distribution is 2 pi r Sigma(r, tau) on the window, from uniforms u in [0, 1).

    Returns (radii, r_in, r_out), [r_in, r_out] being where Sigma(r, tau) >
    edge_fraction * its peak.
    """
    r_in, r_out = ring_window(tau, r0, edge_fraction)
    r = np.linspace(r_in, r_out, _CDF_GRID + 1)
    pdf = r * ring_sigma(r, tau, r0)
    cdf = np.concatenate(([0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(r))))
    cdf /= cdf[-1]
    return np.interp(u, cdf, r), r_in, r_out


def build(scene):
    from psph.setups import InitialConditions

    s = scene.setup
    n = s.n
    rng = np.random.default_rng(s.seed)
    radius, _, r_out = sample_radii(rng.random(n), s.tau0, s.r0, s.edge_fraction)
    phi = 2.0 * math.pi * rng.random(n)
    cos, sin = np.cos(phi), np.sin(phi)
    v_kepler = np.sqrt(s.central_mass / radius)
    pos = np.zeros((n, 3))
    pos[:, 0], pos[:, 1] = radius * cos, radius * sin
    vel = np.zeros((n, 3))
    vel[:, 0], vel[:, 1] = -v_kepler * sin, v_kepler * cos
    arrays = {
        "position": pos,
        "velocity": vel,
        "mass": np.full(n, s.ring_mass / n),
        "internal_energy": np.full(n, s.sound_speed**2),
        "smoothing_length": np.full(n, scene.kernel.h),
        "ids": np.arange(n, dtype=np.int64),
        "fixed": np.zeros(n, dtype=bool),
    }
    half = s.box_margin * r_out
    lo = np.array([-half, -half, 0.0])
    hi = np.array([half, half, 0.0])
    return InitialConditions(arrays, lo, hi)
