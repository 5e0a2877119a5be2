"""3D shock tube: a Sod tube along x with a square cross-section periodic in y and z.

Particles sit on a cubic lattice of spacing dx = (x_max - x_min) / n_x (cell
centres), ``n_cross`` x ``n_cross`` per x layer; the cross-section is
``n_cross * dx`` wide and periodic (scene ``[boundaries] periodic = ["y",
"z"]``).  The density jump is carried by the masses (m = rho dx^3), as in the
1D tube.  The first and last ``n_wall`` x layers are fixed wall particles.
Ids run x layer by x layer (x slowest), so an x slab is a contiguous id range.
"""
from __future__ import annotations

import numpy as np

from psph.kernels import get_kernel
from psph.scene import NUMBER, Key, non_negative, positive
from psph.setups import shock_tube
from psph.setups.shock_tube import STATE_KEYS, check_interface

SCHEMA = {
    "x_min": Key(NUMBER, 0.0),
    "x_max": Key(NUMBER, 2.0),
    "n_x": Key(int, 210, positive, doc="lattice layers along x (walls included)"),
    "n_cross": Key(int, 10, positive, doc="lattice points per cross-section axis"),
    "x_interface": Key(NUMBER, 1.0),
    **STATE_KEYS,
    "n_wall": Key(int, 5, non_negative, doc="fixed wall layers at each x end"),
}


def check(d: dict):
    s = d["setup"]
    if d["scene"]["dimension"] != 3:
        return (f"kind 'shock_tube_3d' is three-dimensional: set [scene] dimension = 3 "
                f"(got {d['scene']['dimension']})")
    msg = check_interface(s)
    if msg:
        return msg
    if s["n_x"] < 2 * s["n_wall"] + 4:
        return f"n_x = {s['n_x']} leaves fewer than 4 moving layers"
    if sorted(d["boundaries"]["periodic"]) != ["y", "z"]:
        return ("the 3D tube's cross-section is periodic: set [boundaries] periodic = "
                f"[\"y\", \"z\"] (got {d['boundaries']['periodic']!r})")
    k = d["kernel"]
    dx = (s["x_max"] - s["x_min"]) / s["n_x"]
    # the kernel's own support: fixed for the compact kernels, cutoff l for the others
    support = get_kernel(k["type"], 3, k["cutoff"]).support
    # one-period images only, and no particle may meet its own image
    if 2.0 * support * k["h"] >= s["n_cross"] * dx:
        return (f"n_cross = {s['n_cross']} gives a cross-section {s['n_cross'] * dx:g} not wider "
                f"than twice the kernel support {support * k['h']:g}: raise n_cross or lower h")
    return None


def spacing(setup) -> float:
    return (setup.x_max - setup.x_min) / setup.n_x


def build(scene):
    from psph.setups import InitialConditions

    s = scene.setup
    dx = spacing(s)
    k = s.n_cross
    x = s.x_min + (np.arange(s.n_x) + 0.5) * dx
    yz = (np.arange(k) + 0.5) * dx
    gx, gy, gz = np.meshgrid(x, yz, yz, indexing="ij")
    n = gx.size
    pos = np.column_stack((gx.ravel(), gy.ravel(), gz.ravel()))
    layer = np.repeat(np.arange(s.n_x), k * k)
    left = pos[:, 0] < s.x_interface
    fixed = (layer < s.n_wall) | (layer >= s.n_x - s.n_wall)
    arrays = {
        "position": pos,
        "velocity": np.zeros((n, 3)),
        "mass": np.where(left, s.rho_left, s.rho_right) * dx**3,
        "internal_energy": np.where(left, s.u_left, s.u_right).astype(np.float64),
        "smoothing_length": np.full(n, scene.kernel.h),
        "ids": np.arange(n, dtype=np.int64),
        "fixed": fixed,
    }
    lo = np.array([s.x_min, 0.0, 0.0])
    hi = np.array([s.x_max, k * dx, k * dx])
    return InitialConditions(arrays, lo, hi)

#: each particle's own initial state along x, as in the 1D tube (psph.density_check)
initial_density = shock_tube.initial_density
