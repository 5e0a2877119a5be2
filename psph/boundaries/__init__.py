"""Boundaries: walls, periodic images, injectors and sinks.

* walls (:mod:`.walls`): fixed particles that keep their place and take up momentum
* periodic (:mod:`.periodic`): the wrap; the domains make the periodic-image ghosts
* sinks (:mod:`.sinks`): the accretion sphere and the outer sphere remove particles
* injection (:mod:`.injection`): the cone of injectors at L1 adds particles

Sinks and injectors are terms of the ``boundary`` pass (:mod:`psph.physics.terms`):
after the drift and the migration, before the forces.  Each decision is a
function of global state (positions, the step's event counter), so a run with
particles created and removed stays bitwise the same on any rank count.
"""
from __future__ import annotations


def build_boundary_terms(scene, terms) -> list:
    """The sink and injection terms a scene switches on (after the physics terms)."""
    from psph.boundaries.injection import Injection, RateInjection
    from psph.boundaries.sinks import Sinks

    out = []
    b = scene.boundaries
    if b.accretion_radius > 0 or b.outer_radius > 0:
        out.append(Sinks(b.accretion_radius, b.outer_radius))
    if scene.injection.enabled:
        kind = RateInjection if scene.injection.mode == "rate" else Injection
        out.append(kind.from_scene(scene))
    return out
