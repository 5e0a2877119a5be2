"""Periodic boundaries: positions wrap into the box, and ghosts are periodic images.

The images themselves are made by the domain's ghost import
(:func:`psph.decomposition.ghosts.ghost_candidates`); this module holds the
wrap that every domain applies after the drift, with the same arithmetic on
every rank count.
"""
from __future__ import annotations

import numpy as np


def wrap_periodic(pos: np.ndarray, box_lo, period, periodic) -> None:
    """Put positions on the periodic axes back into [lo, lo + L), in place."""
    for a in np.flatnonzero(periodic):
        lo, L = box_lo[a], period[a]
        x = pos[:, a]
        out = (x < lo) | (x >= lo + L)
        if out.any():
            x[out] = lo + np.mod(x[out] - lo, L)
            # mod can round up to exactly L
            x[x >= lo + L] = lo
