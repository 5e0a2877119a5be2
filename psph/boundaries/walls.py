"""Walls: fixed particles (``fixed`` is true) that keep their position and velocity.

The momentum they would have taken is accumulated in ``Simulation.wall_impulse``
so that gas momentum plus wall impulse is the conserved total.  Their
internal energy evolves, so the heat exchanged with the gas stays in the
energy budget.
"""
from __future__ import annotations

import numpy as np


def wall_impulse(store, dt_half: float) -> np.ndarray:
    """The momentum the fixed particles of this rank take up in a half kick."""
    fixed = store["fixed"]
    m = store["mass"][fixed]
    return (m[:, None] * store["acceleration"][fixed]).sum(axis=0) * dt_half
