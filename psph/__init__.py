"""psph: smoothed-particle hydrodynamics with the GASPHER erf kernel, SPH and ASPH."""

__version__ = "0.1.0"
