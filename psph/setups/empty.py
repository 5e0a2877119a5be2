"""An empty domain: no particle at t = 0 (the disc: the primary's potential well fills from L1).

The box [-radius, radius]^dim (centred on the origin, the primary) bounds the
domain decomposition; particles leave through the scene's outer sphere
before they reach it.
"""
from __future__ import annotations

import numpy as np

from psph.scene import NUMBER, Key, positive

SCHEMA = {
    "radius": Key(NUMBER, 0.6, positive, doc="half width of the domain box around the origin"),
}


def check(d: dict):
    r_out = d["boundaries"]["outer_radius"]
    if r_out and r_out > d["setup"]["radius"]:
        return (f"radius = {d['setup']['radius']!r}: must be >= [boundaries] outer_radius = "
                f"{r_out!r}, so that the box holds every particle")
    return None


def build(scene):
    from psph.setups import InitialConditions

    dim = scene.dim
    arrays = {
        "position": np.zeros((0, 3)), "velocity": np.zeros((0, 3)), "mass": np.zeros(0),
        "internal_energy": np.zeros(0), "smoothing_length": np.zeros(0),
        "ids": np.zeros(0, dtype=np.int64), "fixed": np.zeros(0, dtype=bool),
    }
    lo = np.zeros(3)
    hi = np.zeros(3)
    lo[:dim] = -scene.setup.radius
    hi[:dim] = scene.setup.radius
    return InitialConditions(arrays, lo, hi)
