"""Merging (paper section 5.2): coincident and near-coincident pairs become one particle.

Mass, momentum and total energy (kinetic + thermal + external potential) are
conserved to 1e-14 relative, for every kernel, with no inf or NaN.
"""
import numpy as np
import pytest

from psph.kernels import KERNELS
from psph.particles import ParticleStore
from psph.scene import load_scene
from psph.simulation import Simulation

DISC = "jobs/disc_inviscid.toml"


def pair_cloud(gap):
    """A small jittered cloud near (0.3, 0, 0) plus a particle ``gap`` from particle 0."""
    rng = np.random.default_rng(5)
    n = 60
    pos = np.array([0.3, 0.0, 0.0]) + rng.uniform(-0.05, 0.05, (n, 3))
    pos = np.vstack((pos, pos[:1] + [gap, 0.0, 0.0]))
    vel = rng.normal(0, 0.1, (n + 1, 3))
    return {"position": pos, "velocity": vel, "mass": rng.uniform(1, 2, n + 1) * 1e-6,
            "internal_energy": rng.uniform(1e-3, 2e-3, n + 1),
            "smoothing_length": np.full(n + 1, 0.02), "ids": np.arange(n + 1, dtype=np.int64),
            "fixed": np.zeros(n + 1, dtype=bool)}


def totals(arrays, potential):
    m, v = arrays["mass"], arrays["velocity"]
    e = np.sum(m * (0.5 * np.sum(v * v, axis=1) + arrays["internal_energy"]
                    + potential(arrays["position"])))
    return m.sum(), (m[:, None] * v).sum(axis=0), e, np.sum(m * np.linalg.norm(v, axis=1))


@pytest.mark.parametrize("kernel", sorted(KERNELS))
@pytest.mark.parametrize("gap_h", [0.0, 1e-12])
def test_a_close_pair_merges_conserving_mass_momentum_and_energy(kernel, gap_h):
    # given the disc's binary potential, merging on, and a pair gap_h * h apart
    sc = load_scene(DISC, "quick", ["kernel.scheme='none'", f"kernel.type='{kernel}'",
                                    "injection.enabled=false",
                                    "boundaries.accretion_radius=0.0"])
    arrays = pair_cloud(gap_h * 0.02)
    store = ParticleStore.from_arrays({k: v.copy() for k, v in arrays.items()})
    # when the simulation starts (the boundary pass runs before the first forces)
    sim = Simulation(sc, store=store, box=(-0.6 * np.ones(3), 0.6 * np.ones(3)))
    m0, p0, e0, pscale = totals(arrays, sim.potential)
    s = sim.store
    after = {k: s[k] for k in ("position", "velocity", "mass", "internal_energy")}
    m1, p1, e1, _ = totals(after, sim.potential)
    # then one particle is gone, the survivor keeps the lower id, sums are conserved
    assert s.n == len(arrays["ids"]) - 1 and 0 in s["ids"] and 60 not in s["ids"]
    assert sim.counters["merged_count"] == 1
    assert abs(m1 - m0) <= 1e-14 * m0
    assert np.abs(p1 - p0).max() <= 1e-14 * pscale
    assert abs(e1 - e0) <= 1e-14 * abs(e0)
    # and the forces computed after the merge are finite
    for f in ("acceleration", "du_dt", "density", "signal_speed"):
        assert np.all(np.isfinite(s[f])), f


@pytest.mark.parametrize("kernel", sorted(KERNELS))
def test_coincident_particles_without_merging_give_no_inf_or_nan(kernel):
    sc = load_scene(DISC, "quick", ["kernel.scheme='none'", f"kernel.type='{kernel}'",
                                    "injection.enabled=false",
                                    "physics.merging=false"])
    store = ParticleStore.from_arrays(pair_cloud(0.0))
    sim = Simulation(sc, store=store, box=(-0.6 * np.ones(3), 0.6 * np.ones(3)))
    for f in ("acceleration", "du_dt", "density", "signal_speed"):
        assert np.all(np.isfinite(sim.store[f])), f
