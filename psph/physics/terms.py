"""Physics terms: what a scene switches on, each with its fields and its passes.

A term is a small object built once from the scene (:func:`build_terms`).  It
declares

* ``fields``: the particle-store fields it needs (allocated only when the term
  is on, so a hydro-only run has no shear tensor),
* ``passes``: the parts of the step it joins, among :data:`PASSES`,
* ``ghost_fields``: what the second ghost exchange must carry for it.

The simulation allocates the union of the fields and, in each pass, calls the
terms that joined it, in the order of :func:`build_terms`.  Every call is
counted per pass (``term.calls``), so "only what a scene requires" is testable.
"""
from __future__ import annotations

from collections import Counter

#: boundary: after drift and migration (sinks, merging, injectors: may change the set)
#: density / gradient / force: the SPH loops; external: accelerations from outside;
#: potential: the energy monitor's potential energy; timestep: the term's dt limit;
#: kick: the internal energy's update in the kicks (the disc thermodynamics)
PASSES = ("boundary", "density", "gradient", "force", "external", "potential", "timestep",
          "kick")


class Term:
    """Base of every physics term; subclasses set ``name``, ``passes`` and maybe ``fields``."""

    name = "term"
    fields: tuple = ()
    passes: tuple = ()
    ghost_fields: tuple = ()
    #: angular velocity of a rotating frame (only gravity terms set it)
    frame_rotation = 0.0

    def __init__(self):
        self.calls = Counter()

    def count(self, pass_name: str) -> None:
        self.calls[pass_name] += 1

    def __repr__(self):
        return f"<{type(self).__name__} passes={self.passes}>"


class Hydro(Term):
    """Summation density, equation of state, pressure and artificial viscosity (always on).

    The loops themselves live in :mod:`psph.physics.density` and
    :mod:`psph.physics.hydro`; the simulation runs them and counts them here.
    """

    name = "hydro"
    passes = ("density", "force", "timestep")

    def __init__(self, fields=()):
        super().__init__()
        self.fields = tuple(fields)


def build_terms(scene) -> list:
    """The scene's terms, in the order each pass runs them."""
    from psph.boundaries import build_boundary_terms
    from psph.physics.gravity import BinaryGravity, PointMassGravity
    from psph.physics.merging import Merging
    from psph.physics.thermal import Thermal
    from psph.physics.viscosity import PhysicalViscosity

    k = scene.kernel
    with_omega = k.smoothing == "adaptive" and k.adaptive_form in ("grad_h", "symmetrised_omega")
    switch = {"none": (), "morris_monaghan": ("av_alpha", "av_alpha_rate"),
              "cullen_dehnen": ("av_alpha", "div_v")}[scene.physics.av_switch]
    fields = (("omega",) if with_omega else ()) + switch
    terms = [Hydro(fields)]
    ph = scene.physics
    if ph.viscosity == "constant" or (ph.viscosity == "shakura_sunyaev" and ph.alpha_ss > 0):
        m1 = _primary_mass(scene)
        terms.append(PhysicalViscosity(ph.viscosity, ph.nu, ph.alpha_ss, m1,
                                       scene.time.viscous, ph.viscosity_min_neighbours,
                                       ph.viscosity_form, None, ph.viscosity_consistency))
    g = scene.gravity
    if g.kind == "binary":
        terms.append(BinaryGravity(_primary_mass(scene), scene.time.orbital))
    elif g.kind == "point_mass":
        terms.append(PointMassGravity(g.mass, scene.time.orbital))
    thermal = Thermal.from_scene(scene)
    if thermal is not None:
        terms.append(thermal)
    if ph.merging:
        terms.append(Merging(ph.merge_distance))
    terms.extend(build_boundary_terms(scene, terms))
    return terms


def _primary_mass(scene) -> float:
    g = scene.gravity
    if g.kind == "binary":
        return g.m1 / (g.m1 + g.m2)
    return g.mass if g.kind == "point_mass" else 1.0
