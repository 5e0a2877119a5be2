"""Only what a scene asks for: the store's fields and the per-pass call counters."""
import numpy as np

from psph.scene import load_scene
from psph.simulation import Simulation

DISC_FIELDS = {"velocity_gradient", "viscous_stress", "kinematic_viscosity"}


def test_sod_allocates_and_runs_none_of_the_disc_terms():
    # given the Sod tube, when it takes 3 steps
    sim = Simulation(load_scene("jobs/sod_a.toml"))
    for _ in range(3):
        sim.step()
    # then the only term is hydro, its passes ran once per force evaluation (1 + 3),
    # and no field of viscosity exists
    assert [t.name for t in sim.terms] == ["hydro"]
    assert sim.hydro.calls["density"] == 4 and sim.hydro.calls["force"] == 4
    assert not DISC_FIELDS & set(sim.store.field_names)
    assert sim.frame_rotation == 0.0


def test_the_viscous_disc_has_its_terms_and_runs_each_pass():
    sim = Simulation(load_scene("jobs/disc_viscous.toml", "quick"))
    for _ in range(3):
        sim.step()
    names = [t.name for t in sim.terms]
    assert names == ["hydro", "viscosity", "gravity", "merging", "sinks", "injection"]
    # the direct (default) viscosity form needs nu alone; the Flebbe form the tensors too
    fields = set(sim.store.field_names)
    assert "kinematic_viscosity" in fields and not {"velocity_gradient", "viscous_stress"} & fields
    assert sim.term("viscosity").calls["gradient"] == 4
    assert sim.term("viscosity").calls["force"] == 4
    assert sim.term("gravity").calls["external"] == 4
    # the boundary pass runs once at t = 0 and once per step
    for name in ("merging", "sinks", "injection"):
        assert sim.term(name).calls["boundary"] == 4, name
    assert sim.frame_rotation == 1.0
    assert sim.counters["injected_count"] >= sim.term("injection").n_injectors


def test_the_inviscid_disc_has_no_viscosity_term():
    sim = Simulation(load_scene("jobs/disc_inviscid.toml", "quick"))
    assert sim.term("viscosity") is None
    assert not DISC_FIELDS & set(sim.store.field_names)
    assert np.all(np.isfinite(sim.store["acceleration"]))


def test_the_flebbe_form_allocates_the_shear_tensors():
    sim = Simulation(load_scene("jobs/disc_viscous.toml", "quick",
                                ["physics.viscosity_form='flebbe'"]))
    assert DISC_FIELDS <= set(sim.store.field_names)
