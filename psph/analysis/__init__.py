"""Exact references and comparisons of snapshots against them.

- :mod:`psph.analysis.riemann`: exact Riemann solver (Sod B1, blast wave B2)
- :mod:`psph.analysis.shocktube`: L1 errors, shock position, plot and report
  of a 1D shock-tube snapshot (``psph compare``)
"""
from psph.analysis.riemann import RiemannSolution

__all__ = ["RiemannSolution"]
