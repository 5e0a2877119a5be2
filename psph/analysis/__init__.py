"""Exact references and comparisons of snapshots against them.

- :mod:`psph.analysis.riemann`: exact Riemann solver (Sod B1, blast wave B2)
- :mod:`psph.analysis.shocktube`: L1 errors, shock position, plot and report
  of a 1D shock-tube snapshot (``psph compare``)
- :mod:`psph.analysis.disc`: disc particles, latitudinal spread, j(r) and
  T(r) slopes, rates and EEPR of a close-binary disc run (``psph report``)
- :mod:`psph.analysis.disc_plots`: its PNGs, Figs. 2-5 and a swiftsimio
  surface-density map (``psph plot``)
- :mod:`psph.analysis.ring`: the viscous spreading ring (B4, eq. B1), its
  Sigma(r) measurement and L1 error
- :mod:`psph.analysis.freeedge`: the free-edge box (B3), the drift of the mean
  specific total energy and the height of the free front against time
"""
from psph.analysis.riemann import RiemannSolution

__all__ = ["RiemannSolution"]
