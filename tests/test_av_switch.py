"""The artificial-viscosity switches (Morris & Monaghan 1997; Cullen & Dehnen 2010) and
artificial conduction (Price 2008): pairwise conservation, the O(N^2) twin, their
effect on Sod A, resume and rank independence.

Sod A's quick preset (501 particles, dx = 0.2, t = 23) with the cubic spline at
h = 2 dx: the pressure blip at the contact discontinuity, max |p / p* - 1| within
2 length units (5 h) of the exact contact, measured 0.266 without conduction and
0.017 with alpha_u = 1.
"""
import os

import numpy as np
import pytest

from psph.kernels import get_kernel
from psph.neighbours import build_cell_grid
from psph.physics.asph import (GRAD_H, SYMMETRISED, hydro_forces_variable_h,
                               hydro_forces_variable_h_brute)
from psph.physics.hydro import MONAGHAN
from psph.scene import SceneError, load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOD = os.path.join(ROOT, "jobs", "sod_a.toml")


def random_gas(n=220, seed=11):
    rng = np.random.default_rng(seed)
    pos = np.zeros((n, 3))
    pos[:, :3] = rng.uniform(0.0, 1.0, (n, 3))
    vel = rng.normal(0.0, 1.0, (n, 3))
    h = 0.12 * rng.uniform(0.7, 1.4, n)
    mass = rng.uniform(0.5, 1.5, n) / n
    rho = rng.uniform(0.8, 1.2, n)
    pres = rng.uniform(0.5, 1.5, n)
    cs = rng.uniform(0.8, 1.2, n)
    omega = rng.uniform(0.9, 1.1, n)
    alpha = rng.uniform(0.1, 1.0, n)
    u = rng.uniform(0.5, 1.5, n)
    return pos, vel, h, mass, rho, pres, cs, omega, alpha, u


@pytest.mark.parametrize("form", [SYMMETRISED, GRAD_H])
def test_switch_and_conduction_conserve_momentum_and_energy_pair_by_pair(form):
    pos, vel, h, mass, rho, pres, cs, omega, alpha, u = random_gas()
    k = get_kernel("cubic", 3)
    cutoff = k.support * h.max()
    grid = build_cell_grid(pos, np.arange(len(pos)), cutoff, 3)
    o = grid.order
    acc, dudt, vsig, divv = hydro_forces_variable_h(
        np.arange(len(pos)), pos[o], vel[o], mass[o], h[o], rho[o], pres[o], cs[o], omega[o],
        grid.cell_coord, grid.cell_start, grid.dims, grid.cell_size, k.code, 3, k.norm,
        k.support, form, MONAGHAN, 1.0, 2.0, 0.1, True, alpha[o], 1.0, u[o])
    m, v = mass[o], vel[o]
    dp = np.sum(m[:, None] * acc, axis=0)
    assert np.all(np.abs(dp) < 1e-14 * np.sum(m[:, None] * np.abs(acc), axis=0))
    work = m * np.sum(v * acc, axis=1)
    de = np.sum(m * dudt) + np.sum(work)
    assert abs(de) < 1e-14 * (np.sum(np.abs(m * dudt)) + np.sum(np.abs(work)))
    # the conduction alone conserves energy too, and moves heat from hot to cold
    _, dudt0, _, _ = hydro_forces_variable_h(
        np.arange(len(pos)), pos[o], vel[o], mass[o], h[o], rho[o], pres[o], cs[o], omega[o],
        grid.cell_coord, grid.cell_start, grid.dims, grid.cell_size, k.code, 3, k.norm,
        k.support, form, MONAGHAN, 1.0, 2.0, 0.1, True, alpha[o], 0.0, u[o])
    heat = m * (dudt - dudt0)
    assert abs(heat.sum()) < 1e-14 * np.abs(heat).sum()
    assert np.corrcoef(heat, u[o])[0, 1] < 0
    # and the O(N^2) twin agrees
    acc_b, dudt_b = hydro_forces_variable_h_brute(
        o, pos, vel, mass, h, rho, pres, cs, omega, k.code, 3, k.norm, k.support, form,
        MONAGHAN, 1.0, 2.0, 0.1, True, alpha, 1.0, u)
    assert np.abs(acc - acc_b).max() < 1e-12 * np.abs(acc).max()
    assert np.abs(dudt - dudt_b).max() < 1e-12 * np.abs(dudt).max()


def run_sod(sets, end=None):
    from psph.simulation import Simulation

    sim = Simulation(load_scene(SOD, "quick", sets))
    end = sim.scene.scene.end_time if end is None else end
    while sim.time < end:
        sim.step(end - sim.time)
    return sim


def test_morris_monaghan_alpha_rises_in_the_shock_and_stays_at_its_floor_elsewhere():
    sim = run_sod(["kernel.scheme=sph", "kernel.h=0.4", "physics.av_switch=morris_monaghan"],
                  end=10.0)
    s = sim.store
    x = s["position"][:, 0]
    a = s["av_alpha"]
    moving = ~s["fixed"]
    shock = 50.0 + 1.0736 * sim.time   # the exact shock speed (jobs/sod_a.toml)
    # ahead of the shock the gas is at rest: alpha stays at alpha_min = 0.1 (measured
    # at most 0.10007: the lattice's own tiny motions)
    ahead = moving & (x > shock + 3.0)
    assert ahead.any() and a[ahead].max() < 0.101
    # in the shock it rises (measured peak 0.449 at t = 10); in the rarefaction, which
    # expands, it stays at its floor (measured at most 0.100003)
    at = moving & (np.abs(x - shock) < 1.5)
    assert a[at].max() > 0.35
    fan = moving & (x > 50.0 - 1.0 * sim.time + 1.0) & (x < 50.0 - 0.3 * sim.time)
    assert fan.any() and a[fan].max() < 0.101
    assert np.all((a >= 0.1) & (a <= 1.0))


def test_cullen_dehnen_alpha_rises_in_the_shock_and_stays_at_its_floor_elsewhere():
    sim = run_sod(["kernel.scheme=sph", "kernel.h=0.4", "physics.av_switch=cullen_dehnen"],
                  end=10.0)
    s = sim.store
    x = s["position"][:, 0]
    a = s["av_alpha"]
    moving = ~s["fixed"]
    shock = 50.0 + 1.0736 * sim.time
    # alpha_loc needs a compression that grows (d(div v)/dt < 0): at rest, in the
    # rarefaction and at the walls alpha stays exactly at alpha_min = 0.1
    quiet = moving & ((x > shock + 3.0) | (x < 50.0 - 0.3 * sim.time))
    assert quiet.any() and np.all(a[quiet] == 0.1)
    # in and behind the shock it is raised (measured peak 0.213 at t = 10)
    at = moving & (np.abs(x - shock) < 1.5)
    assert a[at].max() > 0.18
    assert np.all((a >= 0.1) & (a <= 1.0))


def contact_blip(sim):
    from psph.analysis.riemann import RiemannSolution

    sc = sim.scene.setup
    g = sim.scene.eos.gamma
    sol = RiemannSolution(sc.rho_left, 0.0, (g - 1) * sc.rho_left * sc.u_left,
                          sc.rho_right, 0.0, (g - 1) * sc.rho_right * sc.u_right, g,
                          x0=sc.x_interface)
    s = sim.store
    xc = sc.x_interface + sol.u_star * sim.time
    near = np.abs(s["position"][:, 0] - xc) < 2.0
    return float(np.max(np.abs(s["pressure"][near] / sol.p_star - 1.0)))


def test_conduction_shrinks_the_pressure_blip_at_the_contact():
    base = ["kernel.scheme=sph", "kernel.h=0.4"]
    without = contact_blip(run_sod(base))
    with_c = contact_blip(run_sod(base + ["physics.conduction=1.0"]))
    # measured 0.266 and 0.017
    assert without > 0.2
    assert with_c < 0.03


@pytest.mark.parametrize("sets, match", [
    (["physics.av_switch=morris_monaghan", "physics.artificial_viscosity=none"],
     "a switch needs a viscosity"),
    (["physics.av_switch=morris_monaghan", "physics.alpha_min=2.0"],
     "alpha_min = 2.0 exceeds alpha = 1.0"),
    (["physics.conduction=-1"], "conduction = -1.*must be >= 0"),
    (["physics.conduction=1.0", "time.block_steps=true"], "one global time step"),
    (["physics.av_switch=cullen"],
     "accepted values are 'none', 'morris_monaghan', 'cullen_dehnen'"),
])
def test_bad_switch_input_is_refused_naming_the_key(sets, match):
    with pytest.raises(SceneError, match=match):
        load_scene(SOD, "quick", sets)


SWITCHES = ("morris_monaghan", "cullen_dehnen")


def switched(switch):
    return ["kernel.scheme=asph", f"physics.av_switch={switch}", "physics.conduction=1.0"]


@pytest.mark.parametrize("switch", SWITCHES)
def test_switch_and_conduction_resume_bitwise(tmp_path, switch):
    from psph.io.checkpoint import list_checkpoints, read_checkpoint
    from psph.run import resume_run, run_scene

    sc = load_scene(SOD, "quick", switched(switch))
    straight, split = str(tmp_path / "straight"), str(tmp_path / "split")
    run_scene(sc, straight, steps=40, progress=False)
    run_scene(sc, split, steps=20, progress=False)
    resume_run(split, steps=40, progress=False)
    a, b = (read_checkpoint(list_checkpoints(os.path.join(d, "checkpoints"))[-1])
            for d in (straight, split))
    assert a.step == b.step == 40 and "av_alpha" in a.arrays
    for key in a.arrays:
        assert a.arrays[key].tobytes() == b.arrays[key].tobytes(), key


@pytest.mark.skipif(__import__("shutil").which("mpirun") is None, reason="no mpirun")
@pytest.mark.parametrize("switch", SWITCHES)
def test_switch_and_conduction_bitwise_on_1_and_2_ranks(tmp_path, switch):
    import subprocess
    import sys

    from psph.io.snapshot import read_snapshot

    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    out = {}
    for p in (1, 2):
        cmd = [sys.executable, "-m", "psph.cli", "run", SOD, "--preset", "quick", "--steps",
               "100", "--quiet", "--overwrite", "--out", str(tmp_path / f"p{p}")]
        cmd += [a for x in switched(switch) for a in ("--set", x)]
        if p > 1:
            cmd = ["mpirun", "-n", str(p), "--oversubscribe"] + cmd
        done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        snap = read_snapshot(str(tmp_path / f"p{p}" / "snapshot_0001.h5"))
        order = np.argsort(snap["ids"])
        out[p] = {k: snap[k][order] for k in ("position", "velocity", "internal_energy",
                                               "density", "smoothing_length")}
    for k in out[1]:
        assert np.array_equal(out[1][k], out[2][k]), k


@pytest.mark.parametrize("switch", ["morris_monaghan", "cullen_dehnen"])
def test_a_particle_without_neighbours_keeps_a_finite_alpha_and_signal_speed(switch):
    # given the quick Sod A tube with a switch and a gas particle moved far from the
    # rest (no neighbour: density 0, flown ballistically), evaluated twice
    from psph.guards import non_finite_state
    from psph.simulation import Simulation

    sim = Simulation(load_scene(SOD, "quick", [f"physics.av_switch={switch}",
                                               "physics.isolated_particles=ballistic"]))
    s = sim.store
    lonely = int(np.flatnonzero(~s["fixed"])[len(s["ids"]) // 2])
    s["position"][lonely, 0] = 1000.0
    sim.compute_forces()
    sim.step()
    # then it has density 0 and no neighbour, yet its alpha, alpha rate and signal speed
    # are finite (its div v was 0 / 0 = NaN, which the time-step minimum dropped: the
    # run went on to "time step inf"), and the step guard finds nothing
    assert s["density"][lonely] == 0.0 and s["neighbours"][lonely] == 0
    for name in ("av_alpha", "signal_speed"):
        assert np.all(np.isfinite(s[name])), name
    if s.has("av_alpha_rate"):
        assert np.all(np.isfinite(s["av_alpha_rate"]))
    assert non_finite_state(sim) == ""
    assert np.isfinite(sim.dt) and sim.dt > 0
