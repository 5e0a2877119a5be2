"""GASPHER summation density of a uniform gas, with and without the volume self term."""
import numpy as np
import pytest

from psph.physics.density import volume_self_term
from psph.scene import SceneError, resolve
from psph.simulation import Simulation


def lattice_density(dim, self_term, ratio, n, kernel="gasper"):
    sim = Simulation(resolve({
        "scene": {"name": "density", "dimension": dim, "end_time": 1.0},
        "kernel": {"type": kernel, "h": ratio / n, "cutoff": 3.0, "self_term": self_term},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n, "jitter": 0.3, "rho": 1.0},
    }))
    return sim.store["density"].mean()


@pytest.mark.parametrize("dim,n", [(1, 400), (2, 40), (3, 14)])
def test_paper_gasper_underestimates_and_volume_term_recovers_uniform_density(dim, n):
    # given a unit-density gas on a lattice jittered by 0.3 spacings, h = 2 dx
    plain = lattice_density(dim, "exclude", 2.0, n)
    fixed = lattice_density(dim, "volume", 2.0, n)
    # then the paper's sum (self term excluded) misses about a third of the mass
    # (measured 0.72, 0.68, 0.66 in 1D, 2D, 3D: benchmarks/density_lattice.py)
    assert 0.6 < plain < 0.75
    # and the self-consistent volume self term brings the mean within 1 %
    assert abs(fixed - 1.0) < 0.01


def test_volume_self_term_solves_its_equation():
    # rho erfc(R/h) = sum_{j != i} m_j W_ij with V = m / rho the particle's own ball
    from scipy.special import erfc

    rng = np.random.default_rng(1)
    others = rng.uniform(0.2, 2.0, 100)
    m = rng.uniform(0.5, 1.5, 100) * 1e-3
    h = 0.05
    rho = volume_self_term(others, m, h, 3)
    radius = (m / (rho * 4 * np.pi / 3)) ** (1 / 3)
    assert np.max(np.abs(rho * erfc(radius / h) - others) / others) < 1e-12


def test_volume_self_term_is_only_for_gasper():
    with pytest.raises(SceneError, match="self_term = 'volume' is a GASPHER density correction"):
        lattice_density(1, "volume", 2.0, 50, kernel="cubic")
