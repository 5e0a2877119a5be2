"""Walls: fixed particles (``fixed`` is true) that keep their position and velocity.

The momentum they would have taken is accumulated in ``Simulation.wall_impulse``
so that gas momentum plus wall impulse is the conserved total.  Their
internal energy evolves, so the heat exchanged with the gas stays in the
energy budget.
"""
from __future__ import annotations

import math

import numpy as np


def wall_impulse(store, dt_half: float) -> np.ndarray:
    """The momentum the fixed particles of this rank take up in a half kick."""
    fixed = store["fixed"]
    m = store["mass"][fixed]
    return (m[:, None] * store["acceleration"][fixed]).sum(axis=0) * dt_half


def thin_wall_error(key: str, rows: int, spacing: float, h: float):
    """Error text when ``rows`` layers of wall particles ``spacing`` apart are thinner than
    2 h, else None; ``key`` is the setup key that sets the layers.

    Gas pushed against a wall thinner than 2 h leaks through it (measured on the 1D
    tube, 501 particles: a particle behind the wall at 1.25 h thick with the Gaussian,
    at 1 h with the cubic spline; no leak at 2 h with either).
    """
    if rows * spacing >= 2.0 * h * (1 - 1e-9):
        return None
    return (f"{key} = {rows} makes walls {rows * spacing:g} thick, less than "
            f"2 h = {2.0 * h:g}: gas leaks through them; set {key} >= "
            f"{math.ceil(2.0 * h / spacing * (1 - 1e-9))} or lower kernel.h")
