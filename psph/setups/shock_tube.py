"""1D shock tube (paper section B1/B2): two gas states, walls of fixed particles.

Particles are equally spaced on [x_min, x_max]; the density jump is carried by
the masses (m = rho dx on each side), as in the paper.  The first and last
``n_fixed`` particles are walls: they keep their positions and velocities.
The gas is at rest unless ``v_left`` / ``v_right`` set it moving (colliding
streams); the walls stay at rest.
"""
from __future__ import annotations

import numpy as np

from psph.boundaries.walls import thin_wall_error
from psph.scene import NUMBER, Key, non_negative, positive

#: the two gas states at rest, shared with the 3D tube
STATE_KEYS = {
    "rho_left": Key(NUMBER, check=positive),
    "rho_right": Key(NUMBER, check=positive),
    "u_left": Key(NUMBER, check=positive, doc="specific internal energy, left"),
    "u_right": Key(NUMBER, check=positive, doc="specific internal energy, right"),
}

SCHEMA = {
    "x_min": Key(NUMBER, 0.0),
    "x_max": Key(NUMBER, 100.0),
    "n_particles": Key(int, 2001, positive),
    "x_interface": Key(NUMBER, 50.0),
    **STATE_KEYS,
    "n_fixed": Key(int, 5, non_negative, doc="fixed wall particles at each end"),
    "v_left": Key(NUMBER, 0.0, doc="velocity of the left gas (colliding streams: v_left > 0)"),
    "v_right": Key(NUMBER, 0.0, doc="velocity of the right gas"),
    "summation_masses": Key(bool, False,
                            doc="masses scaled so that the summation density of the "
                            "uniform lattice reads rho_left / rho_right (removes the "
                            "kernel's lattice bias; default: m = rho dx, the paper's)"),
}


def check_interface(s: dict):
    """The diaphragm must lie inside the tube (error text or None)."""
    if not s["x_min"] < s["x_interface"] < s["x_max"]:
        return (f"x_interface = {s['x_interface']} must lie inside (x_min, x_max) = "
                f"({s['x_min']}, {s['x_max']})")
    return None


def check(d: dict):
    s = d["setup"]
    if d["scene"]["dimension"] != 1:
        return (f"kind 'shock_tube' is one-dimensional: set [scene] dimension = 1 "
                f"(got {d['scene']['dimension']})")
    msg = check_interface(s)
    if msg:
        return msg
    if d["boundaries"]["periodic"]:
        # wrapping would carry a wall particle onto the other wall (and the end
        # particles at x_min and x_max would coincide)
        return (f"the tube is closed by walls at x_min and x_max: [boundaries] periodic = "
                f"{d['boundaries']['periodic']!r} would wrap one wall onto the other; "
                "set periodic = [] (for a periodic box use kind = 'lattice')")
    if s["n_particles"] < 2 * s["n_fixed"] + 4:
        return f"n_particles = {s['n_particles']} leaves fewer than 4 moving particles"
    dx = (s["x_max"] - s["x_min"]) / (s["n_particles"] - 1)
    k = d["kernel"]
    if s["summation_masses"] and (k["self_term"] in ("volume", "shepard")
                                  or k["normalisation"] != "unit"):
        return (f"summation_masses = true with [kernel] self_term = {k['self_term']!r}, "
                f"normalisation = {k['normalisation']!r}: the lattice sum is taken for a "
                "kernel whose self term is included or excluded and normalisation 'unit'; "
                "drop summation_masses or use kernel.scheme = 'sph' / 'asph'")
    if s["n_fixed"]:
        return thin_wall_error("n_fixed", s["n_fixed"], dx, d["kernel"]["h"])
    return None


def spacing(setup) -> float:
    return (setup.x_max - setup.x_min) / (setup.n_particles - 1)


def build(scene):
    from psph.setups import InitialConditions

    s = scene.setup
    n = s.n_particles
    dx = spacing(s)
    x = s.x_min + dx * np.arange(n, dtype=np.float64)
    left = x < s.x_interface
    pos = np.zeros((n, 3))
    pos[:, 0] = x
    fixed = np.zeros(n, dtype=bool)
    if s.n_fixed:
        fixed[: s.n_fixed] = True
        fixed[-s.n_fixed:] = True
    vel = np.zeros((n, 3))
    if s.v_left or s.v_right:
        vel[:, 0] = np.where(left, s.v_left, s.v_right)
        vel[fixed] = 0.0
    mass = np.where(left, s.rho_left, s.rho_right) * dx
    if s.summation_masses:
        mass = mass / lattice_bias(scene.kernel, dx)
    arrays = {
        "position": pos,
        "velocity": vel,
        "mass": mass,
        "internal_energy": np.where(left, s.u_left, s.u_right).astype(np.float64),
        "smoothing_length": np.full(n, scene.kernel.h),
        "ids": np.arange(n, dtype=np.int64),
        "fixed": fixed,
    }
    lo = np.array([s.x_min, 0.0, 0.0])
    hi = np.array([s.x_max, 0.0, 0.0])
    return InitialConditions(arrays, lo, hi)


def lattice_bias(kernel, dx: float) -> float:
    """b = rho_summation / rho of an infinite uniform 1D lattice of spacing dx.

    m = rho dx, so b = dx sum_j W(|j| dx, h) (j = 0 only when the kernel keeps its
    self term).  Constant h: h = kernel.h.  Adaptive h: the h of rho h = m eta,
    i.e. h = eta dx / b, solved with b by fixed-point iteration (it converges in a
    few steps: b is within a per cent of 1 for eta >= 1).
    """
    from psph.kernels import get_kernel

    self_term = {"auto": None, "include": True, "exclude": False}[kernel.self_term]
    spec = get_kernel(kernel.type, 1, kernel.cutoff, kernel.normalisation, self_term)
    reach = int(np.ceil(spec.support * max(kernel.h, 4.0 * kernel.eta * dx) / dx)) + 2
    j = np.arange(-reach, reach + 1, dtype=np.float64)
    if not spec.self_term:
        j = j[j != 0]
    r = np.abs(j) * dx
    if kernel.smoothing != "adaptive":
        return float(dx * np.sum(spec.w(r, kernel.h)))
    b = 1.0
    for _ in range(200):
        new = float(dx * np.sum(spec.w(r, kernel.eta * dx / b)))
        if abs(new - b) <= 1e-15 * new:
            break
        b = new
    return new


def initial_density(setup, position):
    """Each particle's own initial state: rho_left left of the diaphragm, else rho_right."""
    return np.where(position[:, 0] < setup.x_interface, setup.rho_left, setup.rho_right)
