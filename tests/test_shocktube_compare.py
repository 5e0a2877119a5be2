"""Shock-tube comparison against synthetic snapshots that sample the exact solution.

The synthetic snapshot is what a perfect 1D Lagrangian code would hold: each
side has its own particle mass (m_L, m_R: the contact is a Lagrangian
surface), particle cell edges sit where the exact cumulative mass is a
multiple of m, each particle at its cell's mass midpoint, density = m / cell
width (the exact cell average), velocity and internal energy exact at x_i,
pressure = (gamma - 1) rho_i e_i.  The only error left is the discretisation
floor: at most one cell per discontinuity whose average straddles the jump,
an error that scales with the particle spacing.
"""
import numpy as np
import pytest
import tomli_w

from psph.analysis.riemann import RiemannSolution
from psph.analysis.shocktube import (
    QUANTITIES, compare_snapshot, default_window, exact_for_snapshot, l1_errors,
    measured_shock_position, shock_summary)
from psph.io.snapshot import read_snapshot, write_snapshot_serial

SOD = dict(gamma=1.4, rho_left=1.0, rho_right=0.125, u_left=2.5, u_right=2.0)  # p = 1, 0.1
# paper B1, first variant: rho1/rho2 = 3, e1/e2 = 2, gamma = 5/3
PAPER_B1 = dict(gamma=5.0 / 3.0, rho_left=3.0, rho_right=1.0, u_left=2.0, u_right=1.0)
# paper B2 blast wave: rho1/rho2 = 1, p1/p2 = e1/e2 = 1e4, gamma = 5/3
BLAST = dict(gamma=5.0 / 3.0, rho_left=1.0, rho_right=1.0, u_left=1.5e4, u_right=1.5)

N_LEFT, N_RIGHT, N_FIXED = 2000, 500, 5


def _positions_and_cells(sol, t, x_min, x_max, m_l, m_r, n_l, n_r):
    """Particle positions and cell widths from the exact cumulative mass."""
    waves = np.array(list(sol.wave_positions(t).values()))
    eps = 1e-12
    grid = np.sort(np.concatenate([np.linspace(x_min, x_max, 400_001), waves - eps, waves + eps]))
    grid = grid[(grid >= x_min) & (grid <= x_max)]
    rho = sol.sample(grid, t)[0]
    # trapezoid on a grid with a node either side of every jump: exact to O(dx^2)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(grid))])
    edges_mass = np.concatenate([np.arange(n_l + 1) * m_l, n_l * m_l + np.arange(1, n_r + 1) * m_r])
    edges_mass[-1] = min(edges_mass[-1], cum[-1])
    edges = np.interp(edges_mass, cum, grid)
    mid_mass = 0.5 * (edges_mass[1:] + edges_mass[:-1])
    return np.interp(mid_mass, cum, grid), np.diff(edges)


def write_synthetic(path, states, t=0.2, x_min=0.0, x_max=1.0, x_interface=0.5,
                    kind="shock_tube", density_factor=1.0, n_l=N_LEFT, n_r=N_RIGHT):
    """Write a snapshot whose particles sample the exact solution; returns the path."""
    g = states["gamma"]
    rho_l, rho_r = states["rho_left"], states["rho_right"]
    sol = RiemannSolution(rho_l, 0.0, (g - 1) * rho_l * states["u_left"],
                          rho_r, 0.0, (g - 1) * rho_r * states["u_right"], g, x0=x_interface)
    m_l = rho_l * (x_interface - x_min) / n_l
    m_r = rho_r * (x_max - x_interface) / n_r
    x, width = _positions_and_cells(sol, t, x_min, x_max, m_l, m_r, n_l, n_r)
    mass = np.concatenate([np.full(n_l, m_l), np.full(n_r, m_r)])
    _, u, _, e = sol.sample(x, t)
    rho = density_factor * mass / width
    fixed = np.zeros(len(x), dtype=np.uint8)
    fixed[:N_FIXED] = fixed[-N_FIXED:] = 1
    h = 2.0 * m_r / rho_r
    n = len(x)
    pos3 = np.zeros((n, 3))
    pos3[:, 0] = x
    vel3 = np.zeros((n, 3))
    vel3[:, 0] = u
    arrays = {
        "Coordinates": pos3, "Velocities": vel3, "Masses": mass,
        "InternalEnergies": e, "Densities": rho, "Pressures": (g - 1) * rho * e,
        "SmoothingLengths": np.full(n, h), "ParticleIDs": np.arange(n, dtype=np.int64),
        "IsFixed": fixed,
    }
    scene = {
        "scene": {"name": f"synthetic_{kind}", "dimension": 1, "t_end": t},
        "kernel": {"type": "cubic", "h": h},
        "eos": {"gamma": g},
        "setup": {"kind": kind, "x_min": x_min, "x_max": x_max, "x_interface": x_interface,
                  "rho_left": rho_l, "rho_right": rho_r, "u_left": states["u_left"],
                  "u_right": states["u_right"], "n_fixed": N_FIXED},
    }
    write_snapshot_serial(path, arrays, time=t, step=100, dimension=1, box_size=[x_max - x_min],
                          scene_text=tomli_w.dumps(scene))
    return path


# The floor measured with these resolutions is 1e-4 to 3e-4 (density,
# pressure) and 0 (velocity, internal energy); 1e-3 leaves room.
L1_FLOOR = 1e-3


@pytest.mark.parametrize("states,t", [(SOD, 0.2), (PAPER_B1, 0.15), (BLAST, 0.002)],
                         ids=["sod", "paper_B1", "blast"])
def test_exact_sampling_gives_the_floor(tmp_path, states, t):
    # given a snapshot sampling the exact solution, when compared, then every
    # L1 error is below the discretisation floor and the shock is found
    # within one particle spacing
    snap = read_snapshot(write_synthetic(tmp_path / "s.hdf5", states, t=t))
    sol = exact_for_snapshot(snap)
    err = l1_errors(snap)
    for q in QUANTITIES:
        assert 0.0 <= err[q] < L1_FLOOR, (q, err[q])
    assert err["n_particles"] > 500
    x_exact = sol.shock_position(t)
    x = snap["position"][:, 0]
    spacing = np.diff(np.sort(x))[np.searchsorted(np.sort(x), x_exact) - 1]
    assert abs(measured_shock_position(snap, sol) - x_exact) < spacing


def test_sod_window_is_the_waves_plus_margin(tmp_path):
    # given Sod at t = 0.2 in [0, 1], then the window is rarefaction head - 0.05
    # to shock + 0.05 (not clipped: the walls are far)
    snap = read_snapshot(write_synthetic(tmp_path / "s.hdf5", SOD, t=0.2))
    sol = exact_for_snapshot(snap)
    a, b = default_window(snap, sol)
    pos = sol.wave_positions(0.2)
    assert a == pytest.approx(pos["left_head"] - 0.05, abs=1e-14)
    assert b == pytest.approx(pos["right_shock"] + 0.05, abs=1e-14)


def test_window_is_clipped_at_the_walls(tmp_path):
    # given Sod late (the shock near the right end), then the window stops
    # 10 h + n_fixed right-end spacings before x_max
    snap = read_snapshot(write_synthetic(tmp_path / "s.hdf5", SOD, t=0.27))
    h = snap.scene["kernel"]["h"]
    dx_r = snap["mass"][-1] / SOD["rho_right"]
    a, b = default_window(snap)
    assert b == pytest.approx(1.0 - 10 * h - N_FIXED * dx_r, rel=1e-12)
    assert a > 0.0


def test_one_percent_density_perturbation(tmp_path):
    # given the exact snapshot with every density 1 % high, then the density L1
    # is 1e-2 to within 1e-3 (exactly 0.01/1.01 up to the floor: the particle
    # volumes m/rho shrink by 1.01 too) and the other quantities are unaffected
    exact = read_snapshot(write_synthetic(tmp_path / "a.hdf5", SOD))
    snap = read_snapshot(write_synthetic(tmp_path / "b.hdf5", SOD, density_factor=1.01))
    e0, e1 = l1_errors(exact), l1_errors(snap)
    assert abs(e1["density"] - 1e-2) < 1e-3
    assert abs(e1["density"] - 0.01 / 1.01) < 5e-4
    assert e1["velocity"] == pytest.approx(e0["velocity"], abs=1e-12)
    assert e1["internal_energy"] == pytest.approx(e0["internal_energy"], abs=1e-12)


def test_explicit_window(tmp_path):
    snap = read_snapshot(write_synthetic(tmp_path / "s.hdf5", SOD))
    err = l1_errors(snap, window=(0.3, 0.6))
    x = snap["position"][:, 0]
    assert err["window"] == (0.3, 0.6)
    assert err["n_particles"] == np.count_nonzero((x >= 0.3) & (x <= 0.6))
    with pytest.raises(ValueError, match="a < b"):
        l1_errors(snap, window=(0.6, 0.3))


def test_compare_snapshot_writes_png_and_report(tmp_path):
    # given a snapshot, when compare_snapshot runs, then a valid PNG lies next to
    # it and the report names the scene, kernel, errors and shock offset
    path = write_synthetic(tmp_path / "sod_0001.hdf5", SOD)
    report, err = compare_snapshot(path)
    png = tmp_path / "sod_0001_compare.png"
    assert err["png"] == str(png)
    data = png.read_bytes()
    assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"
    for word in ("synthetic_shock_tube", "cubic", "t = 0.2", "density", "internal_energy",
                 "pressure", "velocity", "window", "shock", " h"):
        assert word in report, word
    assert abs(err["shock"]["offset_h"]) < 0.5  # one spacing = h/2 at the shock
    assert err["density"] < L1_FLOOR


def test_compare_snapshot_custom_png_and_window(tmp_path):
    path = write_synthetic(tmp_path / "s.hdf5", SOD)
    out = tmp_path / "plots" / "x.png"
    out.parent.mkdir()
    report, err = compare_snapshot(path, png_path=out, window=(0.25, 0.9))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert err["window"] == (0.25, 0.9)
    assert "[0.25, 0.9]" in report


def test_blast_wave_shock_summary(tmp_path):
    # given the blast wave (thin dense shell), then the shock found from the
    # right is the front, within half an h of the exact one
    snap = read_snapshot(write_synthetic(tmp_path / "s.hdf5", BLAST, t=0.002))
    summary = shock_summary(snap)
    assert abs(summary["offset_h"]) < 0.5


def test_not_a_shock_tube_is_an_error(tmp_path):
    snap = read_snapshot(write_synthetic(tmp_path / "s.hdf5", SOD, kind="box"))
    with pytest.raises(ValueError, match=r"setup\.kind = 'box'.*shock_tube"):
        l1_errors(snap)
    with pytest.raises(ValueError, match=r"setup\.kind"):
        compare_snapshot(tmp_path / "s.hdf5")
