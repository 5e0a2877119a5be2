"""Snapshots carry the scene's true units, and swiftsimio, yt and psph read them alike.

Given a 30-step quick disc run (binary units: d = 1e11 cm, rho0 d^3, d / v0 =
1941 s, T0) and a 5-step shock tube (dimensionless), when the snapshots are
read by psph, swiftsimio and yt (psph.io.to_yt), then:

* ``/Units`` holds the scene's units (BinaryUnits) and each dataset the cgs
  factor its exponents give, flagged physical, not comoving; a dimensionless
  scene says so in ``/Header UnitSystem`` and keeps 1 for every unit;
* swiftsimio returns the stored numbers bit for bit, in units that are the
  scene's to its 5 significant figures (swiftsimio rounds every unit to 5
  figures of its nearest base unit, ``find_nearest_base_unit``: 5e-5 relative
  at most per unit, so 2e-4 for a density, M / L^3);
* yt returns the positions, velocities, densities and time in cgs to
  round-off (1e-14), and its z projection of ("gas", "density") holds the
  snapshot's mass (to 1e-4) and, for one particle, the column of psph's own
  cubic kernel (to 1 %);
* ``psph info`` prints the same figures, for the snapshot and the checkpoint.
"""
import os
import re

import h5py
import numpy as np
import pytest
import swiftsimio as sw
import yt

from psph.cli import main
from psph.io import to_yt
from psph.io.snapshot import SnapshotError, read_snapshot, write_snapshot_serial
from psph.kernels import get_kernel
from psph.run import run_scene
from psph.scene import load_scene
from psph.units import BinaryUnits

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: swiftsimio keeps 5 significant figures of each unit (at most 5e-5 relative each)
SWIFTSIMIO_ROUNDING = 5e-5


def sw_tol(n_units):
    """Tolerance of a swiftsimio value in cgs whose unit is a product of n_units units."""
    return dict(rtol=n_units * SWIFTSIMIO_ROUNDING, atol=0)


@pytest.fixture(scope="module")
def disc(tmp_path_factory):
    out = tmp_path_factory.mktemp("disc")
    sc = load_scene(os.path.join(ROOT, "jobs", "disc_inviscid.toml"), "quick")
    summary = run_scene(sc, str(out / "run"), steps=30, progress=False)
    return summary.snapshots[-1], BinaryUnits.from_scene(sc), out / "run"


@pytest.fixture(scope="module")
def tube(tmp_path_factory):
    out = tmp_path_factory.mktemp("tube")
    sc = load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick")
    return run_scene(sc, str(out / "run"), steps=5, progress=False).snapshots[-1]


def test_disc_snapshot_and_checkpoint_carry_the_binary_units(disc):
    path, units, run_dir = disc
    L, M, T = units.length, units.mass, units.time
    assert L == 1e11 and abs(T - 1941.016) < 1e-3 and M == pytest.approx(1e-9 * 1e33, rel=1e-15)
    expected = {"Coordinates": L, "SmoothingLengths": L, "Masses": M, "Velocities": L / T,
                "Densities": M / L ** 3, "InternalEnergies": (L / T) ** 2,
                "Pressures": M / (L * T * T), "ParticleIDs": 1.0}
    ckpt = sorted((run_dir / "checkpoints").glob("*.h5"))[-1]
    with h5py.File(path, "r") as f, h5py.File(ckpt, "r") as c:
        for grp in (f, c):
            u = grp["Units"].attrs
            assert float(u["Unit length in cgs (U_L)"][0]) == L
            assert float(u["Unit mass in cgs (U_M)"][0]) == M
            assert float(u["Unit time in cgs (U_t)"][0]) == T
            assert float(u["Unit temperature in cgs (U_T)"][0]) == units.temperature
            assert float(u["Unit current in cgs (U_I)"][0]) == 1.0
            assert grp["Header"].attrs["UnitSystem"] == "binary"
        for name, factor in expected.items():
            a = f["PartType0"][name].attrs
            got = float(a["Conversion factor to CGS (not including cosmological corrections)"][0])
            assert got == pytest.approx(factor, rel=1e-14), name
            assert a["Value stored as physical"][0] == 1, name
            assert a["Property can be converted to comoving"][0] == 0, name
    assert abs(units.temperature - 2.1437e7) < 1e3


def test_swiftsimio_yt_and_psph_agree_on_a_disc_snapshot(disc):
    path, units, _ = disc
    L, M, T = units.length, units.mass, units.time
    ours = read_snapshot(path)
    assert ours.units["system"] == "binary" and ours.units["length"] == L

    data = sw.load(path)
    order = np.argsort(np.asarray(data.gas.particle_ids), kind="stable")
    sw_pos, sw_vel = data.gas.coordinates[order], data.gas.velocities[order]
    sw_rho = data.gas.densities[order]
    # the stored numbers, bit for bit, and physical (not comoving) values
    assert np.array_equal(sw_pos.value, ours["position"])
    assert np.array_equal(sw_vel.value, ours["velocity"])
    assert np.array_equal(sw_rho.value, ours["density"])
    assert not sw_pos.comoving and not sw_rho.comoving
    assert float(data.metadata.units.units["Unit length in cgs (U_L)"].to_value("cm")) == L
    assert float(data.metadata.units.units["Unit time in cgs (U_t)"].to_value("s")) == T
    # in cgs: the scene's units to swiftsimio's 5 figures
    np.testing.assert_allclose(sw_pos.to_value("cm"), ours["position"] * L, **sw_tol(1))
    np.testing.assert_allclose(sw_vel.to_value("cm/s"), ours["velocity"] * L / T, **sw_tol(2))
    np.testing.assert_allclose(sw_rho.to_value("g/cm**3"), ours["density"] * M / L ** 3,
                               **sw_tol(4))
    assert float(data.metadata.time.to_value("s")) == pytest.approx(ours.time * T,
                                                                    rel=SWIFTSIMIO_ROUNDING)

    ds = to_yt(path)
    ad = ds.all_data()
    yorder = np.argsort(ad["io", "particle_index"].d, kind="stable")
    y_pos = np.column_stack([ad["io", f"particle_position_{a}"].to_value("cm")[yorder]
                             for a in "xyz"])
    y_vel = np.column_stack([ad["io", f"particle_velocity_{a}"].to_value("cm/s")[yorder]
                             for a in "xyz"])
    y_rho = ad["io", "density"].to_value("g/cm**3")[yorder]
    np.testing.assert_allclose(y_pos, ours["position"] * L, rtol=1e-14, atol=0)
    np.testing.assert_allclose(y_vel, ours["velocity"] * (L / T), rtol=1e-14, atol=0)
    np.testing.assert_allclose(y_rho, ours["density"] * (M / L ** 3), rtol=1e-14, atol=0)
    np.testing.assert_allclose(ad["io", "particle_mass"].to_value("g")[yorder],
                               ours["mass"] * M, rtol=1e-14, atol=0)
    assert float(ds.current_time.to_value("s")) == pytest.approx(ours.time * T, rel=1e-14)
    # swiftsimio and yt agree with each other (in cgs, to swiftsimio's unit rounding)
    np.testing.assert_allclose(y_pos, sw_pos.to_value("cm"), **sw_tol(1))
    np.testing.assert_allclose(y_rho, sw_rho.to_value("g/cm**3"), **sw_tol(4))


def test_yt_projection_is_the_surface_density(disc, tmp_path):
    path, units, _ = disc
    ours = read_snapshot(path)
    ds = to_yt(path)
    p = yt.ProjectionPlot(ds, "z", ("gas", "density"), buff_size=(400, 400))
    sigma = p.frb["gas", "density"]
    assert str(sigma.units) == "g/cm**2"
    w = p.frb.bounds
    area = ((w[1] - w[0]) / 400 * (w[3] - w[2]) / 400).to_value("cm**2")
    # the whole domain is in the frame: the map holds the snapshot's mass
    assert float(sigma.d.sum() * area) == pytest.approx(ours["mass"].sum() * units.mass, rel=1e-4)
    png = p.save(str(tmp_path / "sigma.png"))[0]
    assert os.path.getsize(png) > 10_000


SCENE_ONE = """
[scene]
name = "one"
dimension = 3
end_time = 1.0
[kernel]
type = "cubic"
h = 0.1
"""


def test_yt_smooths_with_psph_kernel_support(tmp_path):
    """One particle: yt's column density through it is psph's cubic kernel integrated in z.

    Its density is 0 (no neighbours, the self term excluded): yt weighs by
    m / rho, and to_yt hands it a positive density so that no pixel is NaN.
    """
    h, m = 0.1, 2.0
    path = str(tmp_path / "one.h5")
    arrays = {"Coordinates": np.array([[0.5, 0.5, 0.5]]), "Velocities": np.zeros((1, 3)),
              "Masses": np.array([m]), "Densities": np.array([0.0]),
              "SmoothingLengths": np.array([h]), "ParticleIDs": np.array([7])}
    write_snapshot_serial(path, arrays, time=0.0, step=0, dimension=3, box_size=[1, 1, 1],
                          scene_text=SCENE_ONE)
    ds = to_yt(path, bbox=[[0, 1], [0, 1], [0, 1]])
    assert ds.kernel_name == "cubic"
    n = 200
    frb = yt.ProjectionPlot(ds, "z", ("gas", "density"), buff_size=(n, n)).frb
    sigma = frb["gas", "density"].to_value("code_mass/code_length**2")
    centres = (np.arange(n) + 0.5) / n
    kernel = get_kernel("cubic", 3)
    z = np.linspace(-2 * h, 2 * h, 4001)
    for j in (100, 110, 120, 135):  # R = 0.0025 ... 0.0875 = 0.875 h from the particle
        R = centres[j] - 0.5
        column = m * np.trapezoid(kernel.w(np.sqrt(R * R + z * z), h), z)
        assert sigma[100, j] == pytest.approx(column, rel=1e-2), R  # frb is indexed [y, x]
    assert sigma[100, 145] == 0.0  # R = 1.025 x 2h: outside the support
    assert not np.isnan(sigma).any()


def test_shock_tube_units_say_dimensionless(tube, capsys):
    ours = read_snapshot(tube)
    assert ours.units == {"system": "dimensionless", "mass": 1.0, "length": 1.0, "time": 1.0,
                          "current": 1.0, "temperature": 1.0}
    with h5py.File(tube, "r") as f:
        for name, ds in f["PartType0"].items():
            assert "dimensionless" in ds.attrs["Expression for physical CGS units"], name
            assert ds.attrs["Conversion factor to CGS (not including cosmological "
                            "corrections)"][0] == 1.0
    data = sw.load(tube)
    order = np.argsort(np.asarray(data.gas.particle_ids), kind="stable")
    assert np.array_equal(np.asarray(data.gas.coordinates)[order][:, 0], ours["position"][:, 0])
    assert float(data.metadata.time) == ours.time
    assert main(["info", tube]) == 0
    out = capsys.readouterr().out
    assert "units: dimensionless" in out
    with pytest.raises(SnapshotError, match="1D snapshot: psph.io.to_yt loads 3D"):
        to_yt(tube)


def test_psph_info_prints_the_units(disc, capsys):
    path, units, run_dir = disc
    snap = read_snapshot(path)
    assert main(["info", path]) == 0
    out = capsys.readouterr().out
    assert re.search(r"units: binary: length 1e\+11 cm, mass 1e\+24 g, time 1941\.02 s, "
                     r"velocity 5\.15194e\+07 cm/s, temperature 2\.1437e\+07 K", out), out
    assert f"time {snap.time:.6g} ({snap.time * units.time:.6g} s)" in out
    ckpt = sorted((run_dir / "checkpoints").glob("*.h5"))[-1]
    assert main(["info", str(ckpt)]) == 0
    assert "units: binary: length 1e+11 cm, mass 1e+24 g, time 1941.02 s" in \
        capsys.readouterr().out
