"""Disc diagnostics (psph.analysis.disc) and ``psph plot`` / ``psph report`` on synthetic runs.

The synthetic disc run is placed analytically, so every number the report
gives is known in advance:

- 3000 disc particles, r_xy log-uniform (stratified) in [0.025, 0.22],
  j = J0 r_xy^0.45 (in the inertial frame), T = T1 (r_xy / 0.1)^-0.6 with 10 %
  log-normal scatter, latitude theta stratified uniform in [-15, 15] deg, so
  90 % of them lie within +-13.5 deg (spread 27 deg);
- decoys that the disc definition must drop: a stream leaving L1 at 0.25
  towards the primary (unbound), fast gas inside the lobe (unbound), gas at
  rest round the secondary (bound, but x > x_L1) and far out at |r| = 2
  (bound, but beyond the outer radius);
- statistics.csv every 1/8 code time to t = 20 with cumulative counts growing
  at 48 injected, 24 accreted, 8 ejected (from t = 4) and 16 merged per code
  time, and EEPR 3.02e-6 with outliers.

The slopes differ from the standard disc's 0.5 and -0.75, so a fit that
returned the reference slope would fail.
"""
import json
import math
import os

import numpy as np
import pytest
import tomli_w

from psph.analysis.disc import (
    DISC_COLUMNS, RocheGeometry, disc_mask, disc_report, disc_structure, format_disc_report,
    inertial_angular_momentum, latitudinal_spread)
from psph.cli import main
from psph.io.snapshot import read_snapshot, write_snapshot_serial
from psph.io.statistics import COLUMNS
from psph.units import BinaryUnits, G_CGS, MSUN_G

H = 5e-3
SCENE = {
    "scene": {"name": "synthetic_disc", "dimension": 3, "end_time": 20.0},
    "kernel": {"type": "gasper", "h": H},
    "eos": {"gamma": 5.0 / 3.0},
    "gravity": {"kind": "binary", "m1": 1.0, "m2": 1.0, "separation": 1e11},
    "injection": {"density": 1e-9, "velocity": 130.0, "temperature": 1e4},
    "boundaries": {"accretion_radius": 0.02, "outer_radius": 0.6},
}
N_DISC = 3000
J_SLOPE, T_SLOPE = 0.45, -0.6
THETA_MAX_DEG = 15.0
T1 = 3e4  # K at r_xy = 0.1
N_STREAM, N_FAST, N_SECONDARY, N_FAR = 100, 100, 50, 20
# statistics: rows at t = i / 8; per code time
RATE_INJ, RATE_ACC, RATE_EJE, RATE_MRG = 48, 24, 8, 16
EEPR = 3.02e-6


def _disc_particles(rng):
    m1 = 0.5
    u = (np.arange(N_DISC) + 0.5) / N_DISC
    r = 0.025 * (0.22 / 0.025) ** rng.permutation(u)
    phi = rng.uniform(0.0, 2 * np.pi, N_DISC)
    theta = np.radians(THETA_MAX_DEG) * (2 * rng.permutation(u) - 1)
    pos = np.column_stack([r * np.cos(phi), r * np.sin(phi), r * np.tan(theta)])
    j = math.sqrt(m1) * 0.22 ** (0.5 - J_SLOPE) * r ** J_SLOPE  # Keplerian at r = 0.22
    v_rot = j / r - r  # inertial azimuthal speed minus the frame's Omega r
    vel = np.column_stack([-v_rot * np.sin(phi), v_rot * np.cos(phi), np.zeros(N_DISC)])
    temp = T1 * (r / 0.1) ** T_SLOPE * np.exp(0.1 * rng.standard_normal(N_DISC))
    return pos, vel, temp


def _decoys(rng):
    s = rng.uniform(0.005, 0.05, N_STREAM)  # stream: within 0.05 of L1, 0.25 towards the primary
    stream = np.column_stack([0.5 - s, rng.uniform(-0.01, 0.01, (N_STREAM, 2))])
    v_stream = np.tile([-0.25, 0.0, 0.0], (N_STREAM, 1))
    r = rng.uniform(0.1, 0.2, N_FAST)  # fast: 3 code speeds radially outwards
    a = rng.uniform(0, 2 * np.pi, N_FAST)
    fast = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(N_FAST)])
    v_fast = 3.0 * fast / r[:, None]
    secondary = np.array([0.9, 0.0, 0.0]) + rng.uniform(-0.02, 0.02, (N_SECONDARY, 3))
    far = np.array([0.0, 2.0, 0.0]) + rng.uniform(-0.05, 0.05, (N_FAR, 3))
    pos = np.concatenate([stream, fast, secondary, far])
    vel = np.concatenate([v_stream, v_fast, np.zeros((N_SECONDARY + N_FAR, 3))])
    return pos, vel, np.full(len(pos), 1e4)


def write_disc_run(run_dir, time=20.0):
    """A synthetic disc run directory; returns (run_dir, is_disc labels by id)."""
    os.makedirs(run_dir, exist_ok=True)
    rng = np.random.default_rng(7)
    pd, vd, td = _disc_particles(rng)
    px, vx, tx = _decoys(rng)
    pos, vel, temp = np.concatenate([pd, px]), np.concatenate([vd, vx]), np.concatenate([td, tx])
    n = len(pos)
    units = BinaryUnits.from_scene(SCENE)
    u = units.u_code(1.0) * temp
    rho = np.ones(n)
    arrays = {
        "Coordinates": pos, "Velocities": vel, "Masses": np.full(n, H ** 3),
        "InternalEnergies": u, "Densities": rho, "Pressures": (2.0 / 3.0) * rho * u,
        "SmoothingLengths": np.full(n, H), "ParticleIDs": np.arange(n, dtype=np.int64),
    }
    text = tomli_w.dumps(SCENE)
    for k, t in enumerate((0.0, time)):  # an empty-ish first snapshot, then the disc
        sub = arrays if k else {key: v[:1] for key, v in arrays.items()}
        write_snapshot_serial(os.path.join(run_dir, f"snapshot_{k:04d}.h5"), sub, time=t,
                              step=1000 * k, dimension=3, box_size=[2.4, 2.4, 1.2],
                              scene_text=text, units=units.cgs())
    with open(os.path.join(run_dir, "scene.toml"), "w") as f:
        f.write(text)
    _write_statistics(os.path.join(run_dir, "statistics.csv"))
    return run_dir, np.arange(n) < N_DISC


def _write_statistics(path):
    cols = COLUMNS + tuple(c for c in DISC_COLUMNS if c not in COLUMNS)
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        for i in range(161):
            t = i / 8
            row = dict.fromkeys(cols, 0.0)
            row.update(step=10 * i, time=t, dt=1 / 80, n=1000 + i,
                       injected_count=RATE_INJ * t, accreted_count=RATE_ACC * t,
                       ejected_count=RATE_EJE * max(0.0, t - 4), merged_count=RATE_MRG * t,
                       bound=900 + i, injected_mass=RATE_INJ * t * H ** 3,
                       energy_error_rate=1e-3 if i < 4 or i in (150, 155) else EEPR)
            f.write(",".join(repr(float(row[c])) for c in cols) + "\n")


@pytest.fixture(scope="module")
def disc_run(tmp_path_factory):
    return write_disc_run(str(tmp_path_factory.mktemp("disc") / "run"))


def test_l1_of_equal_masses_is_halfway():
    g = RocheGeometry(0.5)
    assert g.l1_x == pytest.approx(0.5, abs=1e-14)
    assert g.l1_potential == pytest.approx(-2.0, abs=1e-14)
    # q = M2/M1 = 0.5: dPhi/dx vanishes at L1 (central difference of Phi
    # itself), and L1 is 0.5 + 0.227 log10(1/q) from the primary to within
    # the 0.003 of that fit (Plavec & Kratochvil 1964)
    g = RocheGeometry(2 / 3)
    eps = 1e-5
    phi = g.potential(np.array([[g.l1_x - eps, 0, 0], [g.l1_x + eps, 0, 0]]))
    assert abs(phi[1] - phi[0]) / (2 * eps) < 1e-8
    assert g.l1_x == pytest.approx(0.5 + 0.227 * math.log10(2), abs=3e-3)


def test_disc_particles_are_exactly_the_placed_disc(disc_run):
    # given the disc and its decoys, then the disc mask is the disc, and
    # "bound" adds the two bound decoys (round the secondary, far out)
    run_dir, is_disc = disc_run
    snap = read_snapshot(os.path.join(run_dir, "snapshot_0001.h5"))
    mask = disc_mask(snap["position"], snap["velocity"], snap.scene)
    assert np.array_equal(mask, is_disc)
    s = disc_structure(snap.fields, snap.scene)
    assert s["n_disc"] == N_DISC
    assert s["n_bound"] == N_DISC + N_SECONDARY + N_FAR


def test_inertial_angular_momentum_of_a_circular_orbit():
    # given a Keplerian orbit about M1 = 0.5 seen in the corotating frame,
    # then j = sqrt(M1 r) (the frame's Omega r added back)
    r, phi = 0.15, 0.7
    pos = np.array([[r * np.cos(phi), r * np.sin(phi), 0.0]])
    v = math.sqrt(0.5 / r) - r
    vel = np.array([[-v * np.sin(phi), v * np.cos(phi), 0.0]])
    assert inertial_angular_momentum(pos, vel)[0] == pytest.approx(math.sqrt(0.5 * r), rel=1e-14)


def test_slopes_and_spread(disc_run):
    # given j ~ r^0.45 exactly and T ~ r^-0.6 with 10 % scatter, then the
    # fitted slopes are within 0.005 of 0.45 and 0.02 of -0.6 (the scatter
    # moves a 250-particle bin mean by about 0.6 %), and the spread is
    # 2 x 0.9 x 15 deg = 27 deg to within 0.05 deg (stratified latitudes)
    run_dir, _ = disc_run
    snap = read_snapshot(os.path.join(run_dir, "snapshot_0001.h5"))
    s = disc_structure(snap.fields, snap.scene)
    assert s["profiles"]["j"]["fit"]["slope"] == pytest.approx(J_SLOPE, abs=0.005)
    assert s["profiles"]["temperature"]["fit"]["slope"] == pytest.approx(T_SLOPE, abs=0.02)
    assert s["profiles"]["j"]["fit"]["n_bins"] >= 6
    assert s["spread"]["full_deg"] == pytest.approx(2 * 0.9 * THETA_MAX_DEG, abs=0.05)
    assert s["spread"]["half_deg"] == pytest.approx(0.9 * THETA_MAX_DEG, abs=0.025)


def test_spread_fraction_is_a_quantile():
    # given 401 latitudes evenly from 0 to 40 deg, then the 50 % fan is +-20 deg
    theta = np.radians(np.linspace(0.0, 40.0, 401))
    pos = np.column_stack([np.cos(theta), np.zeros(401), np.sin(theta)])
    assert latitudinal_spread(pos, 0.5)["half_deg"] == pytest.approx(20.0, abs=1e-9)


def test_rates_fractions_and_eepr(disc_run):
    # given counts growing at 48, 24, 8, 16 per code time, then over the last
    # quarter (t = 15..20) the rates and fractions are exact, the g/s factor is
    # the paper's rho0 h^3 d^2 v0, and the EEPR median ignores the outliers
    run_dir, _ = disc_run
    rt = disc_report(run_dir)["rates"]
    assert rt["window"] == (15.0, 20.0)
    assert rt["lines"] == 41
    assert (rt["injection_rate"], rt["accretion_rate"], rt["ejection_rate"],
            rt["merging_rate"]) == (RATE_INJ, RATE_ACC, RATE_EJE, RATE_MRG)
    assert rt["accreted_fraction"] == 0.5
    assert rt["ejected_fraction"] == pytest.approx(1 / 6, rel=1e-14)
    d, rho0 = 1e11, 1e-9
    v0 = math.sqrt(G_CGS * 2 * MSUN_G / d)
    paper = rho0 * H ** 3 * d ** 2 * v0
    assert rt["g_s_per_particle_rate"] == pytest.approx(paper, rel=1e-12)
    assert rt["injection_rate_g_s"] == pytest.approx(RATE_INJ * paper, rel=1e-12)
    assert rt["bound"] == 900 + 160
    assert rt["eepr_median"] == EEPR


def test_explicit_rate_window(disc_run):
    # given a 2-time window, then t = 18..20, and ejection still 8 per code time
    run_dir, _ = disc_run
    rt = disc_report(run_dir, window=2.0)["rates"]
    assert rt["window"] == (18.0, 20.0) and rt["lines"] == 17
    assert rt["ejection_rate"] == RATE_EJE


def test_report_text_and_json(disc_run, tmp_path, capsys):
    run_dir, _ = disc_run
    out = tmp_path / "r.json"
    assert main(["report", run_dir, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "in the disc" in text and "EEPR" in text and str(out) in text
    rep = json.loads(out.read_text())
    assert rep["n_disc"] == N_DISC and rep["rates"]["injection_rate"] == RATE_INJ
    assert format_disc_report(disc_report(run_dir)) in text


PNG = b"\x89PNG\r\n\x1a\n"


def test_plot_disc_run_writes_five_pngs(disc_run, capsys):
    import swiftsimio  # noqa: F401  (installed by jobs/setup.sh: a missing one fails here)
    run_dir, _ = disc_run
    assert main(["plot", run_dir]) == 0
    paths = capsys.readouterr().out.split()
    names = sorted(os.path.basename(p) for p in paths)
    assert names == sorted(["disc_xy.png", "disc_rz.png", "disc_profiles.png",
                            "disc_rates.png", "disc_surface_density.png"])
    for p in paths:
        assert os.path.dirname(p) == os.path.join(run_dir, "plots")
        with open(p, "rb") as f:
            data = f.read()
        assert data.startswith(PNG) and len(data) > 10_000, p


def test_plot_shock_tube_run(tmp_path, capsys):
    from test_shocktube_compare import SOD, write_synthetic

    run = tmp_path / "sod"
    run.mkdir()
    write_synthetic(run / "snapshot_0003.h5", SOD, n_l=400, n_r=100)
    assert main(["plot", str(run)]) == 0
    out = capsys.readouterr().out
    png = run / "plots" / "snapshot_0003_compare.png"
    assert str(png) in out
    assert png.read_bytes().startswith(PNG) and png.stat().st_size > 10_000


@pytest.mark.parametrize("command", ["plot", "report"])
def test_bad_run_directories_are_one_line_errors(tmp_path, capsys, command):
    # given a missing path, an empty directory, a non-disc report target and a
    # file that is not a snapshot, then one "psph: error:" line and status 2
    empty = tmp_path / "empty"
    empty.mkdir()
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "snapshot_0000.h5").write_text("not hdf5")
    cases = [(tmp_path / "missing", "not a directory"), (empty, "has no snapshot_NNNN.h5"),
             (junk, "not a readable HDF5 file")]
    for target, words in cases:
        assert main([command, str(target)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("psph: error: ") and err.count("\n") == 1, err
        assert words in err


def test_report_of_a_shock_tube_run_says_use_compare(tmp_path, capsys):
    from test_shocktube_compare import SOD, write_synthetic

    write_synthetic(tmp_path / "snapshot_0000.h5", SOD, n_l=40, n_r=10)
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("psph: error: ") and err.count("\n") == 1
    assert "not a disc run" in err and "psph compare" in err


def test_disc_run_without_disc_statistics_columns(tmp_path, capsys):
    run_dir, _ = write_disc_run(str(tmp_path / "run"))
    old = tuple(c for c in COLUMNS if c not in DISC_COLUMNS)  # before the disc columns
    with open(os.path.join(run_dir, "statistics.csv"), "w") as f:
        f.write(",".join(old) + "\n" + ",".join(["0.0"] * len(old)) + "\n")
    assert main(["report", run_dir]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "injected_count" in err


def test_circularity_of_circular_and_infalling_orbits(disc_run):
    from psph.analysis.disc import circularity

    rng = np.random.default_rng(5)
    pos, vel, _ = _disc_particles(rng)
    circ = circularity(pos, vel)
    # the placed disc is on circular orbits (v_r = 0): 0 to round-off
    assert circ["n"] > 0 and circ["median"] < 1e-12
    # the same particles falling in at their circular speed: |v_r| / v_phi = 1
    r = np.hypot(pos[:, 0], pos[:, 1])
    j = inertial_angular_momentum(pos, vel)
    v_phi = j / r
    fall = vel - v_phi[:, None] * np.column_stack([pos[:, 0], pos[:, 1], 0 * r]) / r[:, None]
    assert circularity(pos, fall)["median"] == pytest.approx(1.0, rel=1e-12)


def test_energy_budget_per_channel_closes():
    from psph.analysis.disc import energy_budget

    stats = {"total": [-1.0, -3.0], "mass": [1.0, 2.0], "energy_error": [0.0, 0.25],
             "injected_mass": [0.0, 3.0], "injected_energy": [0.0, -6.0],
             "accreted_mass": [0.0, 1.5], "accreted_energy": [0.0, -15.0],
             "ejected_mass": [0.0, 0.5], "ejected_energy": [0.0, 0.5],
             "radiated_energy": [0.0, 10.0]}
    b = energy_budget(stats)
    assert b["injected"]["specific"] == -2.0 and b["accreted"]["specific"] == -10.0
    assert b["present"] == {"mass": 2.0, "energy": -3.0, "specific": -1.5}
    # E - E0 - (E_in - E_acc - E_ej - E_rad) = -3 + 1 - (-6 + 15 - 0.5 - 10) = -0.5
    assert b["closure"] == pytest.approx(-0.5, abs=1e-15)
    assert b["closure_relative"] == pytest.approx(-0.5 / 7.0, abs=1e-15)
    assert b["energy_error"] == 0.25


def test_report_says_too_few_particles_instead_of_nan(disc_run):
    run_dir, _ = disc_run
    rep = disc_report(run_dir)
    for name in ("j", "temperature"):
        rep["profiles"][name]["fit"].update(n_bins=1, slope=float("nan"))
    text = format_disc_report(rep)
    assert text.count("too few particles: 1 bin(s) of 10 or more") == 2
    assert "nan" not in text.split("rates")[0]


def test_surface_density_map_holds_the_mass_and_the_kernel_column():
    from psph.analysis.disc_plots import surface_density_map

    h, w, n = 0.02, 0.6, 480
    pixel = 2 * w / n
    one = surface_density_map(np.array([[0.0, 0.0, 0.1]]), np.array([2.0]), h, w, n)
    # the peak of the Gaussian column exp(-R^2/h^2) / (pi h^2), sampled on the pixel grid
    assert one.sum() * pixel ** 2 == pytest.approx(2.0, rel=1e-9)
    assert one.max() == pytest.approx(2.0 / (math.pi * h * h), rel=0.05)
    rng = np.random.default_rng(2)
    pos = rng.uniform(-0.4, 0.4, (300, 3))
    many = surface_density_map(pos, np.full(300, 0.5), h, w, n)
    assert many.sum() * pixel ** 2 == pytest.approx(150.0, rel=1e-9)
