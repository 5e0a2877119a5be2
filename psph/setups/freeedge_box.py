"""The free-edge box (paper B3): a square of gas at rest with fixed walls on three sides.

The paper's layout: a 4.8 x 4.8 square, particles on a square lattice of
spacing h = 0.05 (the points 0, 0.05, ..., 4.8 on each axis: 97 x 97), mass
m = 3e-5 each, specific internal energy u = 1.9188e-5, at rest.  The left
(x in [0, 0.05]), right (x in [4.75, 4.8]) and bottom (y in [0, 0.05]) sides
are ``wall_rows`` = 2 rows of fixed particles (``fixed`` true: they keep their
positions and zero velocity, psph.boundaries.walls); the top edge, y = 4.8, is
free, so the gas expands upwards into vacuum with no gravity (the paper has
none in this test).  The domain's bounding box reaches ``headroom`` above the
box and beyond its sides (by default 1.5 times as far as the gas can go by the
end time at its vacuum escape speed), so that the MPI decomposition covers the
expanding gas.

The paper calls the two vertical sides "unlimited", so that its gas only
rises; psph's side walls end at the top of the box by default, and the gas
that rises past them spreads sideways over their tops.  ``wall_height`` lets
the side walls reach higher, at the cost of 2 ``wall_rows`` fixed particles
per spacing of height on the two sides.

The density of the gas is m / spacing^2 (0.012 with the paper's values), the
setup's stated initial density (psph.density_check).  The ids run row by row
from the bottom (C order over (y, x)), walls included.
"""
from __future__ import annotations

import math

import numpy as np

from psph.boundaries.walls import thin_wall_error
from psph.scene import NUMBER, Key, in_range, positive

SCHEMA = {
    "length": Key(NUMBER, 4.8, positive, doc="side of the square box (walls included)"),
    "spacing": Key(NUMBER, 0.05, positive, doc="lattice spacing (the paper: = h)"),
    "mass": Key(NUMBER, 3.0e-5, positive, doc="mass of every particle, walls included"),
    "u": Key(NUMBER, 1.9188e-5, positive, doc="specific internal energy, walls included"),
    "wall_rows": Key(int, 2, in_range(1, 100), doc="rows of fixed particles on the left, "
                                                    "right and bottom sides"),
    "wall_height": Key(NUMBER, 0.0, in_range(0.0, 1.0e6),
                       doc="height of the side walls; 0: the box side (the paper's box)"),
    "headroom": Key(NUMBER, 0.0, in_range(0.0, 1.0e9),
                    doc="how far above the box and beyond its sides the domain's bounding "
                        "box (the MPI decomposition's) reaches; 0: auto, HEADROOM_FACTOR x "
                        "the gas's escape speed x end_time"),
}

#: the automatic headroom is this many times the farthest the front can go by the end time
HEADROOM_FACTOR = 1.5

#: lattice points per axis beyond which the setup is refused (1e8 particles in 2D)
MAX_PER_AXIS = 10_000


def escape_speed(scene) -> float:
    """The largest speed the gas can reach expanding into vacuum: 2 c / (gamma - 1) for
    the ideal gas, c = sqrt(gamma (gamma - 1) u); 5 c_s for the isothermal one (whose
    vacuum front has no finite speed; the bound is a choice)."""
    eos = scene.eos
    if eos.type == "isothermal":
        return 5.0 * float(eos.sound_speed)
    g = float(eos.gamma)
    return 2.0 * math.sqrt(g * (g - 1.0) * float(scene.setup.u)) / (g - 1.0)


def headroom(scene) -> float:
    """How far above the box and beyond its sides the domain reaches (the ``headroom`` key, or the auto value)."""
    s = scene.setup
    if s.headroom:
        return float(s.headroom)
    return HEADROOM_FACTOR * escape_speed(scene) * float(scene.scene.end_time)


def per_axis(setup) -> int:
    """Lattice intervals across the box: length / spacing, which must be a whole number."""
    return int(round(setup["length"] / setup["spacing"]))


def check(d: dict):
    s = d["setup"]
    if d["scene"]["dimension"] != 2:
        return (f"kind 'freeedge_box' is two-dimensional: set [scene] dimension = 2 "
                f"(got {d['scene']['dimension']})")
    if d["boundaries"]["periodic"]:
        return (f"the box has walls on three sides and a free top: [boundaries] periodic = "
                f"{d['boundaries']['periodic']!r} would wrap one wall onto another; set "
                "periodic = [] (for a periodic box use kind = 'lattice')")
    ratio = s["length"] / s["spacing"]
    if ratio > MAX_PER_AXIS:
        return (f"length / spacing = {ratio:.6g} lattice intervals per axis (more than "
                f"{MAX_PER_AXIS}): raise spacing or lower length")
    n = per_axis(s)
    if abs(ratio - n) > 1e-9 * max(ratio, 1.0):
        return (f"length = {s['length']!r} is not a whole number of spacings "
                f"(spacing = {s['spacing']!r} gives {ratio:.6g}): set length = "
                f"{max(n, 1) * s['spacing']:.6g} or a spacing that divides it")
    if n - 2 * s["wall_rows"] + 1 < 2:
        return (f"wall_rows = {s['wall_rows']} on {n + 1} lattice columns leaves fewer than 2 "
                f"columns of gas: lower wall_rows or spacing")
    if n - s["wall_rows"] + 1 < 2:
        return f"wall_rows = {s['wall_rows']} leaves fewer than 2 rows of gas above the bottom wall"
    if (s["wall_height"] - s["length"]) / s["spacing"] > MAX_PER_AXIS:
        return (f"wall_height = {s['wall_height']!r} adds "
                f"{(s['wall_height'] - s['length']) / s['spacing']:.6g} rows of side wall "
                f"above the box (more than {MAX_PER_AXIS}): lower wall_height or raise spacing")
    if s["wall_height"] and s["wall_height"] < s["length"]:
        return (f"wall_height = {s['wall_height']!r} is below the box side length = "
                f"{s['length']!r}: the side walls must reach at least the top of the gas "
                "(0: exactly the box side)")
    return thin_wall_error("wall_rows", s["wall_rows"], s["spacing"], d["kernel"]["h"])


def build(scene):
    from psph.setups import InitialConditions

    s = scene.setup
    dx = float(s.spacing)
    n = per_axis(s.to_dict())
    rows = s.wall_rows
    top = s.wall_height or s.length
    # lattice rows up to the box top, then (side walls only) up to wall_height
    n_rows = n + 1 + max(int(math.floor((top - s.length) / dx + 1e-9)), 0)
    j, i = np.meshgrid(np.arange(n_rows), np.arange(n + 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    side = (i < rows) | (i > n - rows)
    keep = (j <= n) | side
    i, j, side = i[keep], j[keep], side[keep]
    count = len(i)
    pos = np.zeros((count, 3))
    pos[:, 0] = i * dx
    pos[:, 1] = j * dx
    arrays = {
        "position": pos,
        "velocity": np.zeros((count, 3)),
        "mass": np.full(count, float(s.mass)),
        "internal_energy": np.full(count, float(s.u)),
        "smoothing_length": np.full(count, scene.kernel.h),
        "ids": np.arange(count, dtype=np.int64),
        "fixed": side | (j < rows),
    }
    # The domain is the MPI decomposition's bounding box: the outer ranks' boxes end at
    # it, and a particle beyond it is not sent as a ghost to a neighbouring rank whose
    # box it is within the cutoff of (measured: the quick box on 2 ranks: a particle
    # above the box lost its neighbours across the cut and its u went negative).
    # So it reaches as far as the gas can go by the end time: up, and sideways for the
    # gas that spills over the side walls' tops.
    room = headroom(scene)
    lo = np.array([-room, 0.0, 0.0])
    hi = np.array([n * dx + room, max((n_rows - 1) * dx, s.length + room), 0.0])
    return InitialConditions(arrays, lo, hi)


def density(setup) -> float:
    """The gas's initial density, m / spacing^2."""
    return float(setup.mass) / float(setup.spacing) ** 2


def initial_density(setup, position):
    """Every particle's stated initial density (psph.density_check): m / spacing^2."""
    return np.full(len(position), density(setup))
