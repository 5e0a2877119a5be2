"""GASPHER's Shepard self term (``[kernel] self_term = "shepard"``).

rho_i = sum_j!=i m_j W_ij / sum_j!=i V_j W_ij with V_j = m_j / rho_j of the cubic
spline at 2 h: a uniform gas reads the cubic spline's density (at 2 h) whatever
GASPHER's own lattice sum.  Measured (``python benchmarks/shepard_density.py``)
rho / rho_true - 1 on periodic lattices, h = 0.99 (h / dx) dx, l = 4:

    perfect lattice, 1D-3D, h / dx = 1-3:          |bias| <= 1e-4
    0.3 dx jittered lattice, h = dx, 1D / 2D / 3D:  +0.99 % / +0.61 % / +0.36 %
    0.3 dx jittered lattice, h = 3 dx:              +0.05 % / +0.01 % / +0.00 %

against -4.9 % to -17.6 % (perfect lattice, h = dx) for the volume self term.
"""
import numpy as np
import pytest

from psph.scene import SceneError, resolve
from psph.simulation import Simulation


def box(dim, k, ratio, jitter, self_term="shepard", cutoff=4.0):
    return resolve({"scene": {"name": "shepard", "dimension": dim, "end_time": 1.0},
                    "kernel": {"type": "gasper", "h": 0.99 * ratio / k, "cutoff": cutoff,
                               "self_term": self_term},
                    "boundaries": {"periodic": ["x", "y", "z"][:dim]},
                    "setup": {"kind": "lattice", "n_per_axis": k, "rho": 1.0, "jitter": jitter,
                              "seed": 2}}, "test")


@pytest.mark.parametrize("dim, k", [(1, 64), (2, 24), (3, 14)])
@pytest.mark.parametrize("ratio, jitter, bound", [(1.0, 0.0, 2e-4), (3.0, 0.0, 2e-4),
                                                  (1.0, 0.3, 0.01), (3.0, 0.3, 0.001)])
def test_a_uniform_gas_reads_its_density_within_one_percent(dim, k, ratio, jitter, bound):
    # given a periodic lattice of unit density (perfect or 0.3 dx jittered)
    sim = Simulation(box(dim, k, ratio, jitter))
    # then the mean Shepard density is the true one within the bound (measured above; the
    # bounds leave 1 % at most: psph's target for a uniform gas)
    assert abs(float(np.mean(sim.store["density"])) - 1.0) < bound


def test_the_volume_self_term_misses_what_shepard_meets():
    # the 3D lattice at h = dx: the volume self term reads 0.82 of the density
    rho = float(np.mean(Simulation(box(3, 14, 1.0, 0.0, "volume")).store["density"]))
    assert rho < 0.9


@pytest.mark.parametrize("override, words", [
    ({"cutoff": 3.0}, "cutoff = 3 .*kernel.cutoff >= 4"),
    ({"type": "cubic"}, "self_term = 'shepard' is a GASPHER density correction")])
def test_bad_combinations_are_refused_in_one_line(override, words):
    d = box(3, 8, 1.0, 0.0).to_dict()
    d["kernel"].update(override)
    with pytest.raises(SceneError, match=words):
        resolve(d, "test")


def auto(kernel, dim=3, **sections):
    raw = {"scene": {"name": "auto", "dimension": dim, "end_time": 1.0},
           "kernel": {"h": 0.1} | kernel,
           "boundaries": {"periodic": ["x", "y", "z"][:dim]},
           "setup": {"kind": "lattice", "n_per_axis": 12}} | sections
    return resolve(raw, "test").to_dict()["kernel"]["self_term"]


@pytest.mark.parametrize("kernel, dim, sections, expected", [
    ({"type": "gasper"}, 3, {}, "shepard"),
    ({"type": "gasper"}, 1, {}, "shepard"),
    ({"scheme": "gasper"}, 2, {}, "shepard"),
    ({"type": "gasper", "cutoff": 3.0}, 3, {}, "volume"),
    ({"type": "gasper"}, 3, {"time": {"block_steps": True}}, "volume"),
    ({"type": "gasper", "neighbour_cap": 40}, 3, {}, "volume"),
    ({"type": "gasper", "normalisation": "printed"}, 1, {}, "exclude"),
    ({"type": "gasper", "normalisation": "printed"}, 3, {}, "volume"),
    ({"scheme": "gasper_paper"}, 3, {}, "exclude"),
    ({"type": "gasper", "self_term": "volume"}, 3, {}, "volume"),
    ({"type": "cubic"}, 3, {}, "include"),
    ({"scheme": "sph"}, 2, {}, "include"),
])
def test_auto_names_the_density_form_the_run_uses(kernel, dim, sections, expected):
    # given a scene that leaves self_term to "auto" (or sets it); then the resolved scene,
    # which every snapshot and checkpoint stores, names the form: GASPHER's default is the
    # Shepard density, the volume self term where Shepard cannot run
    assert auto(kernel, dim, **sections) == expected


def test_a_stored_scene_from_before_keeps_the_paper_form():
    # given the scene of a checkpoint written when "auto" meant j != i for GASPHER
    from psph.scene import stored_scene

    text = '[kernel]\ntype = "gasper"\nself_term = "auto"\n'
    # then reading it back keeps that meaning (a resumed run continues the same physics)
    assert stored_scene(text)["kernel"]["self_term"] == "exclude"
    assert stored_scene('[kernel]\ntype = "cubic"\nself_term = "auto"\n')["kernel"][
        "self_term"] == "auto"
    assert stored_scene('[kernel]\ntype = "gasper"\nself_term = "shepard"\n')["kernel"][
        "self_term"] == "shepard"


def glass(dim, k, ratio, iterations, self_term="shepard"):
    d = box(dim, k, ratio, 0.0, self_term).to_dict()
    d["setup"] = {"kind": "lattice", "n_per_axis": k, "rho": 1.0, "seed": 2,
                  "glass_iterations": iterations}
    return resolve(d, "test")


@pytest.mark.parametrize("dim, k, iterations", [(2, 24, 200), (3, 10, 100)])
@pytest.mark.parametrize("ratio", [1.0, 2.0])
def test_a_relaxed_glass_reads_its_density_within_one_percent(dim, k, iterations, ratio):
    # given a glass: random points relaxed by a soft repulsion in a periodic box
    sim = Simulation(glass(dim, k, ratio, iterations))
    # then the Shepard density's mean is within 1 % of the true one (measured by
    # benchmarks/shepard_density.py on 24^2 / 14^3 glasses: docs/method.md)
    assert abs(float(np.mean(sim.store["density"])) - 1.0) < 0.01


def test_the_glass_is_a_glass():
    # given the 2D glass of the test above; then no two points are closer than 0.8 dx
    # (random points: 0.0) and the nearest-neighbour distances scatter by under 0.1 dx
    # (the lattice: 0; random points: 0.5 dx)
    from scipy.spatial import cKDTree

    from psph.setups import SETUPS

    x = SETUPS["lattice"].build(glass(2, 24, 1.0, 200)).arrays["position"][:, :2]
    d = cKDTree(x, boxsize=1.0).query(x, k=2)[0][:, 1] * 24
    assert d.min() > 0.8 and 0.02 < d.std() < 0.1


@pytest.mark.parametrize("dim, setup, words", [
    (2, {"glass_iterations": 10, "jitter": 0.2}, "drop jitter"),
    (1, {"glass_iterations": 10}, "in 1D: a relaxed 1D set is the lattice"),
])
def test_bad_glass_input_is_refused(dim, setup, words):
    d = box(dim, 8, 1.0, 0.0).to_dict()
    d["setup"] |= setup
    with pytest.raises(SceneError, match=words):
        resolve(d, "test")


def test_a_glass_needs_a_periodic_box():
    d = box(2, 8, 1.0, 0.0).to_dict()
    d["setup"]["glass_iterations"] = 10
    d["boundaries"]["periodic"] = ["x"]
    with pytest.raises(SceneError, match="glass_iterations = 10: .*periodic"):
        resolve(d, "test")
