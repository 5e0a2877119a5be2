"""Uniform gas on a (optionally jittered) cubic lattice in a box, at rest.

Used for density checks, periodic tests and benchmarks.  With ``jitter`` > 0
each particle moves by a uniform random offset of up to ``jitter`` spacings
per axis (seeded, so every rank builds the same set).
"""
from __future__ import annotations

import numpy as np

import math

from psph.scene import NUMBER, Key, in_range, kernel_radius, non_negative, positive

SCHEMA = {
    "n_per_axis": Key(int, check=positive),
    "length": Key(NUMBER, 1.0, positive, doc="box side"),
    "rho": Key(NUMBER, 1.0, positive),
    "u": Key(NUMBER, 1.0, positive),
    "jitter": Key(NUMBER, 0.0, in_range(0.0, 0.5), doc="random offset in lattice spacings"),
    "seed": Key(int, 1, non_negative),
    "velocity": Key(list, [0.0, 0.0, 0.0], doc="uniform bulk velocity"),
}


def check(d: dict):
    s = d["setup"]
    v = s["velocity"]
    if not 1 <= len(v) <= 3 or not all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                       and math.isfinite(c) for c in v):
        return (f"velocity = {v!r}: must be a list of 1 to 3 finite numbers, "
                "e.g. velocity = [0.3, -0.2, 0.0]")
    periodic = d["boundaries"]["periodic"]
    radius = kernel_radius(d)
    if periodic and radius >= s["length"]:
        # the ghost exchange tries shifts of one period only; a particle would
        # need its own image and images two periods away
        return (f"length = {s['length']!r}: the kernel support {radius:g} (kernel.h = "
                f"{d['kernel']['h']!r}) reaches across the whole periodic box "
                f"(axes {periodic!r}); use kernel.h < "
                f"{s['length'] * d['kernel']['h'] / radius:.4g} or a larger length")
    return None


def cell_centres(k: int, length: float, dim: int):
    """k^dim points at the centres of a cubic lattice of side ``length`` (3 components,
    unused ones zero), in C order; returns (positions, spacing)."""
    dx = length / k
    grid = np.meshgrid(*[(np.arange(k) + 0.5) * dx] * dim, indexing="ij")
    pos = np.zeros((k**dim, 3))
    for a in range(dim):
        pos[:, a] = grid[a].ravel()
    return pos, dx


def build(scene):
    from psph.setups import InitialConditions

    s = scene.setup
    dim = scene.dim
    pos, dx = cell_centres(s.n_per_axis, s.length, dim)
    n = len(pos)
    if s.jitter:
        rng = np.random.default_rng(s.seed)
        pos[:, :dim] += rng.uniform(-s.jitter, s.jitter, (n, dim)) * dx
        pos[:, :dim] %= s.length
    vel = np.zeros((n, 3))
    vel[:, : len(s.velocity)] = np.asarray(s.velocity, dtype=float)[:3]
    vel[:, dim:] = 0.0
    arrays = {
        "position": pos,
        "velocity": vel,
        "mass": np.full(n, s.rho * dx**dim),
        "internal_energy": np.full(n, float(s.u)),
        "smoothing_length": np.full(n, scene.kernel.h),
        "ids": np.arange(n, dtype=np.int64),
        "fixed": np.zeros(n, dtype=bool),
    }
    lo = np.zeros(3)
    hi = np.zeros(3)
    hi[:dim] = s.length
    return InitialConditions(arrays, lo, hi)


def initial_density(setup, position):
    """The lattice's uniform density (psph.density_check)."""
    return np.full(len(position), float(setup.rho))
