"""Uniform gas on a (optionally jittered) cubic lattice in a box, at rest, or on a
relaxed glass-like set of the same number of points.

Used for density checks, periodic tests and benchmarks.  With ``jitter`` > 0
each particle moves by a uniform random offset of up to ``jitter`` spacings
per axis (seeded, so every rank builds the same set).  With ``glass_iterations``
> 0 the points start uniformly random in the periodic box (seeded) and are
relaxed by that many iterations of a soft pair repulsion (:func:`relax_glass`),
which leaves an irregular set with a hole of about a spacing around every
point: a glass, the arrangement SPH codes start uniform gases from.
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
    "glass_iterations": Key(int, 0, non_negative,
                            doc="0: the lattice; N > 0: random points relaxed by N steps of "
                                "a soft repulsion into a glass (every axis periodic)"),
}


def check(d: dict):
    s = d["setup"]
    v = s["velocity"]
    if not 1 <= len(v) <= 3 or not all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                       and math.isfinite(c) for c in v):
        return (f"velocity = {v!r}: must be a list of 1 to 3 finite numbers, "
                "e.g. velocity = [0.3, -0.2, 0.0]")
    periodic = d["boundaries"]["periodic"]
    dim = d["scene"]["dimension"]
    if s["glass_iterations"] and dim == 1:
        return (f"glass_iterations = {s['glass_iterations']} in 1D: a relaxed 1D set is the "
                "lattice itself (and a repulsion of finite reach never closes the wide gaps "
                "of random points on a line); use glass_iterations = 0, with jitter for an "
                "irregular set")
    if s["glass_iterations"] and len(periodic) < dim:
        return (f"glass_iterations = {s['glass_iterations']}: the glass is relaxed in a "
                f"periodic box; set boundaries.periodic = {['x', 'y', 'z'][:dim]!r}, or "
                "glass_iterations = 0 for the lattice")
    if s["glass_iterations"] and s["jitter"]:
        return ("jitter and glass_iterations both set: a glass starts from random points; "
                "drop jitter")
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


def relax_glass(pos: np.ndarray, dim: int, length: float, spacing: float,
                iterations: int) -> np.ndarray:
    """Relax points in the periodic box [0, length)^dim by a soft pair repulsion.

    Each iteration moves every point by 0.1 spacing times
    sum_j (1 - r_ij / 2 dx)^2 e_ij over the points within r_ij < 2 dx (e_ij the unit
    vector from j to i, minimum image), each move capped at 0.1 dx, and wraps the
    points into the box.  Deterministic (a cKDTree's pair list in sorted order).
    """
    from scipy.spatial import cKDTree

    pos = pos.copy()
    reach = 2.0 * spacing
    for _ in range(iterations):
        x = pos[:, :dim]
        pairs = cKDTree(x, boxsize=length).query_pairs(reach, output_type="ndarray")
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
        i, j = pairs[:, 0], pairs[:, 1]
        d = x[i] - x[j]
        d -= length * np.round(d / length)
        r = np.sqrt(np.sum(d * d, axis=1))
        w = np.where(r > 0, (1.0 - r / reach) ** 2 / np.maximum(r, 1e-300), 0.0)
        push = np.zeros_like(x)
        np.add.at(push, i, w[:, None] * d)
        np.add.at(push, j, -w[:, None] * d)
        move = 0.1 * spacing * push
        size = np.sqrt(np.sum(move * move, axis=1))
        cap = 0.1 * spacing
        move *= np.where(size > cap, cap / np.maximum(size, 1e-300), 1.0)[:, None]
        pos[:, :dim] = (x + move) % length
    return pos


def build(scene):
    from psph.setups import InitialConditions

    s = scene.setup
    dim = scene.dim
    pos, dx = cell_centres(s.n_per_axis, s.length, dim)
    n = len(pos)
    if s.glass_iterations:
        rng = np.random.default_rng(s.seed)
        pos[:, :dim] = rng.uniform(0.0, s.length, (n, dim))
        pos = relax_glass(pos, dim, s.length, dx, s.glass_iterations)
    elif s.jitter:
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
