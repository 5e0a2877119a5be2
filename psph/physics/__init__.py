"""Physics terms, one module per term (:mod:`psph.physics.terms` builds a scene's list).

density (summation density, volume self term), eos, hydro (pressure and
artificial viscosity), viscosity (physical shear viscosity), gravity (binary
in its corotating frame, point mass), merging.  Open boundaries (sinks,
injectors) live in :mod:`psph.boundaries`.
"""
