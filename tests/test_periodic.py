"""Periodic boundaries: images as ghosts, wrapping, translation invariance."""
import numpy as np
import pytest

from psph.scene import resolve
from psph.simulation import Simulation


def lattice_scene(dim, kernel, n=12, jitter=0.0, velocity=(0.0, 0.0, 0.0), h=None):
    spacing = 1.0 / n
    return resolve({
        "scene": {"name": "box", "dimension": dim, "end_time": 1.0},
        "kernel": {"type": kernel, "h": h or 1.3 * spacing, "cutoff": 3.0},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n, "jitter": jitter,
                  "velocity": list(velocity)},
    })


@pytest.mark.parametrize("dim", (1, 2, 3))
@pytest.mark.parametrize("kernel", ("cubic", "gaussian", "gasper"))
def test_periodic_lattice_is_translation_invariant(dim, kernel):
    # given a perfect periodic lattice, every particle sees the same neighbourhood
    sim = Simulation(lattice_scene(dim, kernel, n=10 if dim == 3 else 16))
    rho = sim.store["density"]
    assert np.ptp(rho) / rho.mean() < 1e-12
    # the pressure forces cancel by symmetry
    acc = np.abs(sim.store["acceleration"]).max()
    assert acc < 1e-9 * sim.store["sound_speed"].max() ** 2 / sim.scene.kernel.h


@pytest.mark.parametrize("dim", (1, 2))
def test_uniform_flow_through_the_periodic_box_keeps_its_state(dim):
    # a uniform gas moving at a bulk velocity crosses the box and stays uniform
    sim = Simulation(lattice_scene(dim, "gaussian", n=16, velocity=(0.7, 0.3, 0.0)))
    rho0 = sim.store["density"].copy()
    for _ in range(60):
        sim.step()
    assert sim.time > 0.2
    pos = sim.store["position"][:, :dim]
    assert pos.min() >= 0.0 and pos.max() < 1.0
    assert np.abs(sim.store["density"] - rho0).max() / rho0.mean() < 1e-9
    v = sim.store["velocity"][:, :dim]
    assert np.abs(v - np.array([0.7, 0.3])[:dim]).max() < 1e-9


def _settle(courant, t_end=0.05):
    d = lattice_scene(2, "gasper", n=20, jitter=0.3, velocity=(0.2, 0.0, 0.0)).to_dict()
    d["time"]["courant"] = d["time"]["force"] = courant
    sim = Simulation(resolve(d))
    t0 = sim.totals()
    while sim.time < t_end:
        sim.step()
    return t0, sim.totals()


def test_jittered_periodic_gas_conserves_momentum_and_energy():
    # a jittered GASPHER gas settles violently (close pairs feel the 1/r kernel);
    # momentum is conserved to round-off, energy to the leapfrog's truncation error,
    # which shrinks with the step: 3.2e-4 at C = 0.3, 1.2e-4 at 0.15, 3.5e-5 at 0.075
    t0, t1 = _settle(0.15)
    t0b, t1b = _settle(0.075)
    scale = t1["momentum_scale"].sum()
    assert np.abs(t1["momentum"] - t0["momentum"]).max() / scale < 1e-13
    err = abs(t1["total"] - t0["total"]) / t0["total"]
    err_half = abs(t1b["total"] - t0b["total"]) / t0b["total"]
    assert err_half < 1e-4
    assert err_half < 0.5 * err


@pytest.mark.parametrize("reach", (0.4, 0.6, 0.9))
def test_a_support_up_to_the_period_gives_the_exact_periodic_sum(reach):
    # given a jittered 1D periodic lattice of 10 particles whose cubic support 2 h is
    # `reach` of the period (beyond 0.5 a pair meets through two images)
    h = reach / 2.0
    sim = Simulation(resolve({
        "scene": {"name": "b", "dimension": 1, "end_time": 1.0},
        "kernel": {"type": "cubic", "h": h},
        "boundaries": {"periodic": ["x"]},
        "setup": {"kind": "lattice", "n_per_axis": 10, "jitter": 0.4}}))
    x, m = sim.store["position"][:, 0], sim.store["mass"]
    k = sim.physics.kernel
    # then the density is the brute-force sum over the images two periods either way
    # (the scene refuses a support of a whole period or more: psph.setups.lattice.check)
    r = np.abs(x[:, None, None] - x[None, :, None] - np.arange(-2, 3)[None, None, :])
    brute = (m[None, :, None] * k.w(r.ravel(), h).reshape(r.shape)).sum(axis=(1, 2))
    assert np.allclose(sim.store["density"], brute, rtol=1e-13, atol=0)
