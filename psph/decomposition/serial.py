"""The serial domain: periodic wrapping and periodic-image ghosts on one process.

A domain owns what crosses a boundary: wrapping positions, importing ghost
particles within the interaction cutoff (periodic images here; neighbouring
ranks' particles too in :mod:`psph.decomposition`), refreshing the ghosts'
density-pass results (the second exchange of docs/architecture.md section 2) and the
global reductions.  The simulation only talks to this interface, so the MPI
domain slots in without touching the step loop.
"""
from __future__ import annotations

import numpy as np

from psph.boundaries.periodic import wrap_periodic
from psph.decomposition.ghosts import ghost_candidates


class SerialDomain:
    """One process owns every particle; ghosts are periodic images.

    Parameters
    ----------
    box_lo, box_hi : (3,) arrays
        The domain; on periodic axes the period is box_hi - box_lo.
    periodic : sequence of bool (length 3)
    dim : int
    """

    nranks = 1
    rank = 0
    comm = None

    def __init__(self, box_lo, box_hi, periodic, dim):
        self.box_lo = np.asarray(box_lo, dtype=float)
        self.box_hi = np.asarray(box_hi, dtype=float)
        self.periodic = np.asarray(periodic, dtype=bool)
        self.dim = dim
        self.period = np.where(self.periodic, self.box_hi - self.box_lo, 0.0)
        self._src = np.zeros(0, dtype=np.int64)

    def wrap(self, pos: np.ndarray) -> None:
        """Put positions on periodic axes back into [lo, hi)."""
        wrap_periodic(pos, self.box_lo, self.period, self.periodic)

    def ghost_import(self, fields: dict, cutoff: float, send=None) -> dict:
        """Ghost copies of the owned fields (positions shifted by the period).

        ``send``: a mask of the owned rows that may be imaged (default all); the ghosts are
        those of all rows with the others left out, in the same order."""
        if not self.periodic.any():
            self._src = np.zeros(0, dtype=np.int64)
            return {k: v[:0] for k, v in fields.items()}
        pos = fields["position"]
        rows = None if send is None else np.flatnonzero(send)
        idx, shifts = ghost_candidates(pos[:, : self.dim] if rows is None else
                                       pos[rows, : self.dim], self.box_lo[: self.dim],
                                       self.box_hi[: self.dim], cutoff,
                                       self.period[: self.dim])
        if rows is not None:
            idx = rows[idx]
        self._src = idx
        out = {k: v[idx] for k, v in fields.items()}
        p = out["position"]
        p[:, : self.dim] += shifts
        return out

    def ghost_update(self, fields: dict) -> dict:
        """The second exchange: density-pass results for the current ghosts."""
        return {k: v[self._src] for k, v in fields.items()}

    def migrate(self, store) -> None:
        """Nothing leaves a single-process domain."""

    def owns(self, points: np.ndarray) -> np.ndarray:
        """Which of these points this rank owns (all of them)."""
        return np.ones(len(points), dtype=bool)

    def sum(self, x):
        return np.asarray(x, dtype=float).copy()

    def min(self, x: float) -> float:
        return float(x)

    def min_each(self, x) -> np.ndarray:
        """Element-wise global minimum of an array."""
        return np.asarray(x, dtype=float).copy()

    def max(self, x: float) -> float:
        return float(x)
