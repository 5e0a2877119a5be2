"""Initial conditions, one module per setup kind; ``SETUPS`` is the registry.

A setup module provides ``SCHEMA`` (its ``[setup]`` keys, see psph.scene.Key),
optionally ``check(scene_dict) -> error text or None``, and
``build(scene) -> InitialConditions``.  ``build`` is deterministic, so every
rank can build the same global set and keep its own share.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psph.setups import (empty, freeedge_box, lattice, point_explosion, ring, shock_tube,
                         shock_tube_3d)

SETUPS = {
    "shock_tube": shock_tube,
    "lattice": lattice,
    "shock_tube_3d": shock_tube_3d,
    "ring": ring,
    "empty": empty,
    "point_explosion": point_explosion,
    "freeedge_box": freeedge_box,
}


@dataclass
class InitialConditions:
    """Global initial particle arrays and the domain box.

    ``arrays`` maps particle-store field names to arrays over all particles
    (positions and velocities with 3 components).  ``box_lo``/``box_hi`` is
    the domain: the period on periodic axes, a bounding box otherwise.
    """

    arrays: dict
    box_lo: np.ndarray
    box_hi: np.ndarray

    @property
    def n(self) -> int:
        return len(self.arrays["ids"])


def build_initial_conditions(scene) -> InitialConditions:
    """Run the scene's setup."""
    return SETUPS[scene.setup.kind].build(scene)
