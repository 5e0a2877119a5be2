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
    # bounds leave 1 % at most: the target)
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
