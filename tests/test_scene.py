"""Scene validation and the one-line errors a user sees."""
import os
import subprocess
import sys

import pytest

from psph.cli import main
from psph.kernels import KERNELS
from psph.scene import SceneError, load_scene, parse_assignment

JOBS = os.path.join(os.path.dirname(__file__), "..", "jobs")
SOD = os.path.join(JOBS, "sod_a.toml")


def error_line(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, [line for line in err if line.startswith("psph: error")]


@pytest.mark.parametrize("scene", ["sod_a", "sod_b", "blast"])
@pytest.mark.parametrize("kernel", sorted(KERNELS))
def test_shipped_scenes_validate_with_every_kernel(scene, kernel):
    s = load_scene(os.path.join(JOBS, f"{scene}.toml"), overrides=[f"kernel.type={kernel}"])
    assert s.kernel.type == kernel and s.setup.n_particles == 2001 and s.kernel.h == 0.05


def test_presets_and_overrides_apply_in_order():
    s = load_scene(SOD, preset="quick", overrides=["setup.n_particles=601"])
    assert s.setup.n_particles == 601 and s.kernel.h == 0.2


def test_scene_is_frozen():
    s = load_scene(SOD)
    with pytest.raises(AttributeError):
        s.kernel.h = 1.0


@pytest.mark.parametrize("override,fragment", [
    ("kernel.hh=0.05", "[kernel] unknown key 'hh'; accepted keys: scheme, type, h,"),
    ("kernel.h=-0.05", "[kernel] h = -0.05: must be > 0"),
    ("kernel.h=\"big\"", "[kernel] h = 'big' (str): expected a number"),
    ("kernel.type=wendland", "[kernel] type = 'wendland': accepted values are 'cubic', 'gaussian', "
                             "'gasper', 'quintic', 'wendland_c2', 'wendland_c4'"),
    ("scene.dimension=4", "[scene] dimension = 4: accepted values are 1, 2, 3"),
    ("setup.kind=disc", "[setup] kind = 'disc': accepted values are"),
    ("eos.gamma=1", "[eos] gamma = 1.0: must be in (1.0, 10.0]"),
    ("setup.x_interface=200", "x_interface = 200.0 must lie inside"),
    ("boundaries.periodic=[\"y\"]", "entries must be axis names among ['x']"),
    ("kernels.h=1", "unknown section [kernels]"),
])
def test_bad_values_give_one_line_errors_naming_key_value_and_fix(capsys, override, fragment):
    # given a valid scene, when one key is made invalid on the command line
    rc, lines = error_line(capsys, ["run", SOD, "--set", override, "--out", "/nonexistent/x"])
    # then psph exits with 2 and prints exactly one error line naming the problem
    assert rc == 2
    assert len(lines) == 1
    assert fragment in lines[0]


def test_missing_scene_file(capsys):
    rc, lines = error_line(capsys, ["run", "jobs/no_such_scene.toml"])
    assert rc == 2 and "scene file 'jobs/no_such_scene.toml' not found" in lines[0]


def test_malformed_toml(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("[scene\nname = 1\n")
    rc, lines = error_line(capsys, ["run", str(p)])
    assert rc == 2 and "not valid TOML" in lines[0]


def test_missing_required_key(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('[scene]\nname = "x"\ndimension = 1\nend_time = 1.0\n[kernel]\ntype = "cubic"\n'
                 '[setup]\nkind = "shock_tube"\nrho_left = 1.0\nrho_right = 0.5\nu_left = 1.0\n'
                 'u_right = 1.0\n')
    rc, lines = error_line(capsys, ["run", str(p)])
    assert rc == 2 and "[kernel] missing required key 'h'" in lines[0]


def test_unwritable_output_directory(tmp_path, capsys):
    # a path below a regular file cannot be created, even by root
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, lines = error_line(capsys, ["run", SOD, "--preset", "quick", "--out", str(blocker / "out")])
    assert rc == 2 and "cannot create output directory" in lines[0] and "--out DIR" in lines[0]


def test_existing_run_is_not_overwritten_without_asking(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", SOD, "--preset", "quick", "--out", str(out), "--steps", "3", "--quiet"]) == 0
    before = (out / "snapshot_0000.h5").read_bytes()
    rc, lines = error_line(capsys, ["run", SOD, "--preset", "quick", "--out", str(out), "--steps", "3"])
    assert rc == 2 and "already holds a run" in lines[0] and "--overwrite" in lines[0]
    assert (out / "snapshot_0000.h5").read_bytes() == before


def test_unknown_preset(capsys):
    rc, lines = error_line(capsys, ["run", SOD, "--preset", "huge"])
    assert rc == 2 and "no preset 'huge' (presets: quick, fine, resolved, resolved_fine)" in lines[0]


def test_set_parses_toml_values_and_falls_back_to_strings():
    assert parse_assignment("kernel.h=0.1") == {"kernel": {"h": 0.1}}
    assert parse_assignment("kernel.type=cubic") == {"kernel": {"type": "cubic"}}
    assert parse_assignment("boundaries.periodic=[\"x\"]") == {"boundaries": {"periodic": ["x"]}}
    with pytest.raises(SceneError, match="expected section.key=value"):
        parse_assignment("kernel")


def test_psph_entry_point_prints_usage():
    out = subprocess.run([sys.executable, "-m", "psph.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "run" in out.stdout and "compare" in out.stdout


def test_compare_refuses_foreign_and_unsuitable_files_in_one_line(tmp_path, capsys):
    import h5py
    import numpy as np

    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.arange(3)
    foreign = tmp_path / "swift_like.h5"       # SWIFT layout, no psph scene
    with h5py.File(foreign, "w") as f:
        hdr = f.create_group("Header").attrs
        hdr["Time"], hdr["BoxSize"] = [1.0], [1.0, 1.0, 1.0]
        p = f.create_group("PartType0")
        p["Coordinates"] = np.zeros((4, 3))
        p["ParticleIDs"] = np.arange(4)
    text = tmp_path / "text.h5"
    text.write_text("not hdf5")
    for path, fragment in [(other, "not a SWIFT-layout snapshot"), (text, "not a readable HDF5"),
                           (foreign, "carries no scene")]:
        rc, lines = error_line(capsys, ["compare", str(path)])
        assert rc == 2 and len(lines) == 1 and fragment in lines[0]


def test_snapshot_without_swift_header_attributes_is_refused(tmp_path, capsys):
    import h5py
    import numpy as np

    path = tmp_path / "bare.h5"
    with h5py.File(path, "w") as f:
        f.create_group("Header")
        f.create_group("PartType0")["ParticleIDs"] = np.arange(2)
    rc, lines = error_line(capsys, ["info", str(path)])
    assert rc == 2 and "/Header lacks the attribute 'Time'" in lines[0]


@pytest.mark.parametrize("argv,fragment", [
    (["--steps", "-5"], "argument --steps: must be a step number >= 0"),
    (["--end-time", "-1"], "argument --end-time: must be a positive finite time"),
])
def test_impossible_run_limits_are_usage_errors(capsys, argv, fragment):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", SOD, *argv])
    assert exit_info.value.code == 2 and fragment in capsys.readouterr().err


@pytest.mark.parametrize("override,fragment", [
    ("kernel.h=inf", "[kernel] h = inf: must be a finite number"),
    ("scene.end_time=nan", "[scene] end_time = nan: must be a finite number"),
])
def test_non_finite_numbers_are_refused(capsys, override, fragment):
    rc, lines = error_line(capsys, ["run", SOD, "--set", override])
    assert rc == 2 and fragment in lines[0]


def test_3d_tube_cross_section_check_uses_the_kernels_own_support():
    # given a tube whose cross-section (7 dx) is wide enough for l = 2 but not for the
    # quintic spline's fixed support of 3 h, which ignores the cutoff
    sets = ["setup.n_cross=7", "kernel.cutoff=2.0"]
    assert load_scene(os.path.join(JOBS, "sod_3d.toml"), overrides=sets + ["kernel.type=gaussian"])
    with pytest.raises(SceneError, match="twice the kernel support 0.04:"):
        load_scene(os.path.join(JOBS, "sod_3d.toml"), overrides=sets + ["kernel.type=quintic"])


LATTICE = os.path.join(os.path.dirname(__file__), "scenes", "lattice2d.toml")


@pytest.mark.parametrize("scene,overrides,fragment", [
    # wrapping x would carry a wall particle onto the other wall
    (SOD, ['boundaries.periodic=["x"]'],
     "[setup] the tube is closed by walls at x_min and x_max: [boundaries] periodic = ['x'] "
     "would wrap one wall onto the other; set periodic = []"),
    # cubic support 2 h = 1.2 across a unit periodic box
    (LATTICE, ["kernel.h=0.6"],
     "[setup] length = 1.0: the kernel support 1.2 (kernel.h = 0.6) reaches across the whole "
     "periodic box (axes ['x', 'y']); use kernel.h < 0.5 or a larger length"),
    (LATTICE, ['setup.velocity=["a"]'],
     "[setup] velocity = ['a']: must be a list of 1 to 3 finite numbers"),
    (LATTICE, ["setup.velocity=[]"], "[setup] velocity = []: must be a list of 1 to 3"),
    (SOD, ["scene.snapshot_interval=1e-300"],
     "[scene] snapshot_interval = 1e-300 with end_time = 23.0 would write 2.3e+301 snapshots "
     "(more than 100000): raise snapshot_interval to at least 0.00023"),
    (SOD, ["kernel.self_term=volume", "kernel.normalisation=printed"],
     "[kernel] self_term = 'volume' needs normalisation = 'unit'"),
])
def test_scene_combinations_that_cannot_work_are_refused_in_one_line(capsys, scene, overrides,
                                                                     fragment):
    # given a valid scene, when keys are set to a combination that cannot run
    argv = ["run", scene, "--out", "/nonexistent/x"]
    for o in overrides:
        argv += ["--set", o]
    rc, lines = error_line(capsys, argv)
    # then one error line names the problem and the fix, and nothing is run
    assert rc == 2 and len(lines) == 1, lines
    assert fragment in lines[0]


def test_limits_of_the_refusals_accept_what_works():
    # a cutoff of 0.9 of the periodic box still gives the exact periodic sum (one-period
    # images; measured equal to a brute-force sum over 5 images on 1 and 2 ranks), and
    # 1e5 snapshots are allowed
    assert load_scene(LATTICE, overrides=["kernel.h=0.45"]).kernel.h == 0.45
    assert load_scene(SOD, overrides=["scene.snapshot_interval=0.00023"])
    assert load_scene(SOD, overrides=["kernel.self_term=volume"]).kernel.self_term == "volume"
    # the printed normalisation is 1D only: in 2D the volume self term is fine with it
    assert load_scene(LATTICE, overrides=["kernel.type=gasper", "kernel.self_term=volume",
                                          "kernel.normalisation=printed"])


def test_an_end_time_no_allocation_reaches_is_refused_before_the_first_snapshot(tmp_path,
                                                                               capsys):
    out = tmp_path / "run"
    rc, lines = error_line(capsys, ["run", SOD, "--preset", "quick", "--set",
                                    "scene.end_time=1e300", "--out", str(out)])
    assert rc == 2 and len(lines) == 1
    assert lines[0].startswith("psph: error: ") and "end time 1e+300 is 3.67e+301 steps of the " \
        "first time step 0.0273 away (more than 1e+12): set [scene] end_time to the time you " \
        "mean, or stop by step count with --steps N" in lines[0]
    assert not list(out.glob("snapshot_*.h5"))
    # a step-limited run may name any end time
    assert main(["run", SOD, "--preset", "quick", "--set", "scene.end_time=1e300",
                 "--steps", "2", "--out", str(tmp_path / "steps"), "--quiet"]) == 0


@pytest.mark.parametrize("h", ["1e-10", "1e-300"])
def test_a_smoothing_length_far_below_the_spacing_is_one_line_not_an_allocation(capsys, tmp_path,
                                                                                h):
    rc, lines = error_line(capsys, ["run", SOD, "--preset", "quick", "--set", f"kernel.h={h}",
                                    "--out", str(tmp_path / "run")])
    assert rc == 2 and len(lines) == 1
    assert f"kernel.h = {float(h):g} is far below the mean particle spacing 0.2" in lines[0]
    assert lines[0].endswith("set kernel.h to 1-2 particle spacings")
