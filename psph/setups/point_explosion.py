"""A point explosion (Sedov-Taylor blast): energy E released at the centre of a uniform cold gas.

Particles sit on the cell centres of a cubic lattice filling the periodic box
[0, length]^dim (spacing dx = length / n_per_axis, mass rho dx^dim).  With an
even ``n_per_axis`` the box centre is a lattice corner, equidistant from the
2^dim particles around it; the energy ``energy`` is shared, per unit mass,
by the particles within ``blast_radius`` spacings of the centre (the 2^dim
nearest at the default 1).  Every other particle has the internal energy
``u``, a background whose pressure should be negligible behind the shock
(psph.analysis.sedov compares with the similarity solution, which assumes a
zero-pressure background).
"""
from __future__ import annotations

import numpy as np

from psph.scene import NUMBER, Key, in_range, positive

SCHEMA = {
    "n_per_axis": Key(int, 20, positive),
    "length": Key(NUMBER, 1.0, positive, doc="box side"),
    "rho": Key(NUMBER, 1.0, positive),
    "u": Key(NUMBER, 1.0e-6, positive, doc="specific internal energy of the background"),
    "energy": Key(NUMBER, 1.0, positive, doc="energy released at the centre"),
    "blast_radius": Key(NUMBER, 1.0, in_range(0.5, 10.0),
                        doc="particles within this many spacings of the centre share the energy"),
}


def check(d: dict):
    s = d["setup"]
    dim = d["scene"]["dimension"]
    axes = ["x", "y", "z"][:dim]
    if sorted(d["boundaries"]["periodic"]) != axes:
        return ("the explosion sits in a periodic box (no free edges to expand into): set "
                f"[boundaries] periodic = {axes!r} (got {d['boundaries']['periodic']!r})")
    if s["n_per_axis"] % 2:
        return (f"n_per_axis = {s['n_per_axis']} must be even, so that the centre is "
                "equidistant from the particles that take the energy")
    return None


def centre(setup) -> np.ndarray:
    return np.full(3, 0.5 * setup.length)


def build(scene):
    from psph.setups import InitialConditions

    from psph.setups.lattice import cell_centres

    s = scene.setup
    dim = scene.dim
    pos, dx = cell_centres(s.n_per_axis, s.length, dim)
    n = len(pos)
    mass = np.full(n, s.rho * dx**dim)
    r = np.linalg.norm(pos[:, :dim] - centre(s)[:dim], axis=1)
    hot = r <= s.blast_radius * dx * (1 + 1e-9)
    u = np.full(n, float(s.u))
    u[hot] = s.energy / mass[hot].sum()
    arrays = {
        "position": pos,
        "velocity": np.zeros((n, 3)),
        "mass": mass,
        "internal_energy": u,
        "smoothing_length": np.full(n, scene.kernel.h),
        "ids": np.arange(n, dtype=np.int64),
        "fixed": np.zeros(n, dtype=bool),
    }
    lo = np.zeros(3)
    hi = np.zeros(3)
    hi[:dim] = s.length
    return InitialConditions(arrays, lo, hi)
