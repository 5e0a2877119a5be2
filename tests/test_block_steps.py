"""Individual (block) time steps (psph.blocksteps, docs/timesteps.md)."""
import os

import numpy as np
import pytest

from psph.analysis.shocktube import l1_errors
from psph.blocksteps import aligned_level, levels_for
from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics
from psph.particles import ParticleStore
from psph.physics.gravity import roche_potential
from psph.run import run_scene
from psph.scene import load_scene
from psph.simulation import Simulation

JOBS = os.path.join(os.path.dirname(__file__), "..", "jobs")


def run(tmp_path, name, *sets, preset=None):
    scene = load_scene(os.path.join(JOBS, f"{name}.toml"), preset=preset, overrides=list(sets))
    summary = run_scene(scene, str(tmp_path), progress=False)
    return summary, read_snapshot(summary.snapshots[-1]), \
        read_statistics(os.path.join(tmp_path, "statistics.csv"))


def test_levels_are_the_coarsest_power_of_two_within_the_limit():
    delta = 0.1
    dt = np.array([1.0, 0.1, 0.09999, 0.05, 0.0499, 0.1 / 1024, 1e-9])
    lev = levels_for(dt, delta, 16)
    assert lev.tolist() == [0, 0, 1, 1, 2, 10, 17]  # 17: beyond the 16 levels
    steps = np.ldexp(delta, -lev[:-1])
    assert np.all(steps <= dt[:-1]) and np.all(2 * steps[1:] > dt[1:-1])
    # a step may start at tick T only on a level whose ticks divide T
    assert [aligned_level(t, 4) for t in (0, 8, 4, 12, 2, 1, 15)] == [0, 1, 2, 2, 3, 4, 4]


def test_one_level_is_the_global_step_bit_for_bit(tmp_path):
    # given the Sod tube with dt_max below every particle's limit: one level for all
    sets = ("kernel.type=gaussian", "time.dt_max=0.003", "scene.end_time=1.5")
    _, glob, _ = run(tmp_path / "global", "sod_a", *sets)
    _, block, stats = run(tmp_path / "block", "sod_a", *sets, "time.block_steps=true")
    # then block steps take the same steps with the same bits
    for k in ("position", "velocity", "density", "internal_energy"):
        assert np.array_equal(glob[k], block[k]), k
    assert glob.step == block.step == 500


@pytest.mark.slow
def test_sod_with_levels_matches_the_global_step(tmp_path):
    # given the resolved Sod tube (gaussian, h = 2 dx) run both ways
    _, glob, gs = run(tmp_path / "global", "sod_a", "kernel.type=gaussian", preset="resolved")
    _, block, bs = run(tmp_path / "block", "sod_a", "kernel.type=gaussian",
                       "time.block_steps=true", preset="resolved")
    # then the density's L1 error against the exact solution is within 5 % of the global
    # step's (measured: 0.0019676 against 0.0019637) and the energy error within a
    # factor 2 (measured: -4.3e-8 against 2.4e-7)
    l1_g, l1_b = l1_errors(glob)["density"], l1_errors(block)["density"]
    assert l1_b < 1.05 * l1_g, (l1_b, l1_g)
    assert abs(bs["energy_error"][-1]) < 2 * abs(gs["energy_error"][-1])
    # momentum is no longer exact (pairs are evaluated at different times) but
    # second order: 2.2e-7 measured
    assert bs["momentum_error"][-1] < 1e-6


def test_ballistic_particles_each_keep_their_jacobi_constant_on_their_own_level():
    # given four isolated particles on circular orbits at radii 0.05..0.3 in the binary,
    # each limited by its own orbital time 0.02 sqrt(r^3 / M)
    sc = load_scene(os.path.join(JOBS, "disc_viscous.toml"), "quick", [
        "injection.enabled=false", "physics.pressure=false",
        "physics.artificial_viscosity='none'", "physics.viscosity='none'", "time.dt_max=1e-2",
        "time.orbital=0.02", "time.block_steps=true"])
    r = np.array([0.05, 0.1, 0.2, 0.3])
    pos = np.stack((r, np.zeros(4), np.zeros(4)), axis=1)
    vel = np.stack((np.zeros(4), np.sqrt(0.5 / r) - r, np.zeros(4)), axis=1)
    store = ParticleStore.from_arrays({
        "position": pos, "velocity": vel, "mass": np.full(4, 1e-6),
        "internal_energy": np.full(4, 1e-4), "smoothing_length": np.full(4, 1e-3),
        "ids": np.arange(4), "fixed": np.zeros(4, bool)})
    sim = Simulation(sc, store=store, box=(-0.6 * np.ones(3), 0.6 * np.ones(3)))

    def jacobi():
        s = sim.store
        return 0.5 * np.sum(s["velocity"] ** 2, axis=1) + roche_potential(s["position"], 0.5)

    c0 = jacobi()
    # when integrated for one binary orbit
    while sim.time < 2 * np.pi * (1 - 1e-12):
        sim.step(2 * np.pi - sim.time)
    # then they sit on four different levels, the innermost finest, and each keeps its
    # Jacobi constant as its own step allows (measured max 4.0e-6, outermost)
    assert sim.synchronised and sim.store["time_level"].tolist() == [4, 2, 1, 0]
    assert np.abs(jacobi() / c0 - 1).max() < 1e-5
    # (a global step would have taken every particle at the innermost's pace)
    assert sim.counters["block_active"] < 0.5 * 4 * sim.counters["block_substeps"]


def test_outputs_read_synchronised_states_only(tmp_path):
    # given the quick Sod tube with levels and a statistics line every 7 substeps
    _, last, stats = run(tmp_path, "sod_a", "kernel.type=gaussian", "time.block_steps=true",
                         "scene.statistics_every=7", "scene.snapshot_interval=2.0",
                         "scene.end_time=6.0", preset="quick")
    # then the snapshots land on their times exactly, and the monitor's lines are at
    # the ends of cycles: the energy error stays at the global step's level
    assert [read_snapshot(p).time for p in sorted(tmp_path.glob("snapshot_*.h5"))] == \
        [0.0, 2.0, 4.0, 6.0]
    steps = np.array(stats["step"])
    assert np.all(np.diff(steps) >= 7) and abs(stats["energy_error"][-1]) < 1e-5
