"""The free-edge box (paper B3): setup, bad input, the quick run's figures, 1 vs 2 ranks.

The quick preset (25 x 25 lattice, h = spacing = 0.2, T = 2000, about 400
steps) runs in seconds per scheme.  Its measured figures (docs/paper.md, this
machine) are the references of the tolerances below.
"""
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from psph.analysis.freeedge import box_summary, fixed_particles, front_history
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import SceneError, load_scene, resolve
from psph.setups import SETUPS, build_initial_conditions
from psph.setups import freeedge_box

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENE = ROOT / "jobs" / "freeedge_box.toml"
MPIRUN = shutil.which("mpirun")
#: steps of the 1 vs 2 ranks comparison
BITWISE_STEPS = 150

#: quick preset, measured: mean specific total energy drift at T = 2000 (E_tot/M
#: starts at 1.9188e-5) and the 99th-percentile front height (starts at 4.8)
QUICK = {
    "sph": {"drift": 1.3438e-09, "front": 15.013},
    "gasper": {"drift": 3.0119e-10, "front": 13.630},  # the Shepard density
    "gasper_volume": {"drift": 6.3958e-10, "front": 14.431},
    "gasper_paper": {"drift": 3.2450e-09, "front": 21.521},
    "asph": {"drift": -8.3808e-10, "front": 19.866},
    "asph_gradh": {"drift": -8.1286e-10, "front": 19.504},
}
#: the drift must stay within this factor of the measured one (either way): the figure
#: is a sum of round-off-sized energy errors over 400 steps, so a bound, not bits
DRIFT_FACTOR = 1.5
#: and the front within this fraction of the measured height
FRONT_TOLERANCE = 0.02


def box_scene(**setup):
    return resolve({
        "scene": {"name": "box", "dimension": 2, "end_time": 10.0},
        "kernel": {"h": 0.2, "scheme": "sph"},
        "setup": {"kind": "freeedge_box", "spacing": 0.2, "mass": 4.8e-4, **setup},
    })


def test_box_is_registered():
    assert SETUPS["freeedge_box"] is freeedge_box


def test_shipped_scene_is_the_papers_box():
    # given the paper's layout: 4.8 x 4.8, spacing = h = 0.05, m = 3e-5, u = 1.9188e-5
    scene = load_scene(SCENE)
    assert scene.kernel.h == 0.05 and scene.scene.end_time == 2.0e4 and scene.dim == 2
    a = build_initial_conditions(scene).arrays
    # then 97 x 97 lattice points, the 2 outer rows of the left, right and bottom fixed
    pos, fixed = a["position"], a["fixed"]
    assert len(pos) == 97 * 97 and fixed.sum() == 2 * 2 * 97 + 2 * 93
    np.testing.assert_allclose(np.unique(np.round(pos[:, 0], 12)), np.arange(97) * 0.05,
                               rtol=0, atol=1e-12)
    x, y = pos[:, 0], pos[:, 1]
    walls = (x < 0.075) | (x > 4.725) | (y < 0.075)
    assert np.array_equal(fixed, walls)
    assert y.max() == pytest.approx(4.8, abs=1e-12) and np.all(pos[:, 2] == 0)
    assert np.all(a["mass"] == 3e-5) and np.all(a["internal_energy"] == 1.9188e-5)
    assert np.all(a["velocity"] == 0) and np.all(a["smoothing_length"] == 0.05)
    assert np.array_equal(a["ids"], np.arange(len(pos)))
    assert freeedge_box.density(scene.setup) == pytest.approx(0.012, rel=1e-12)


def test_domain_covers_where_the_gas_can_go_by_the_end_time():
    # given the paper's box: c = sqrt(gamma (gamma - 1) u), escape speed 2 c / (gamma - 1)
    scene = load_scene(SCENE)
    c = (5.0 / 3.0 * 2.0 / 3.0 * 1.9188e-5) ** 0.5
    room = 1.5 * 3.0 * c * 2.0e4
    ic = build_initial_conditions(scene)
    # then the bounding box (the MPI decomposition's) reaches that far up and sideways
    np.testing.assert_allclose(ic.box_lo[:2], [-room, 0.0], rtol=1e-12)
    np.testing.assert_allclose(ic.box_hi[:2], [4.8 + room, 4.8 + room], rtol=1e-12)
    # and an explicit headroom replaces it
    ic = build_initial_conditions(box_scene(headroom=7.0))
    np.testing.assert_allclose(ic.box_hi[:2], [11.8, 11.8], rtol=1e-12)


def test_taller_side_walls_extend_only_the_side_columns():
    # given side walls of height 6 on a box of side 4.8, spacing 0.2
    a = build_initial_conditions(box_scene(wall_height=6.0)).arrays
    pos, fixed = a["position"], a["fixed"]
    above = pos[:, 1] > 4.8 + 1e-9
    # then the 6 extra rows hold only wall particles, 2 per side
    assert above.sum() == 6 * 4 and np.all(fixed[above])
    assert pos[above, 1].max() == pytest.approx(6.0, abs=1e-12)


@pytest.mark.parametrize("setup, other, words", [
    ({"length": 4.9}, {}, "is not a whole number of spacings"),
    ({"wall_rows": 1}, {}, "wall_rows = 1 makes walls 0.2 thick, less than 2 h = 0.4"),
    ({"wall_rows": 12}, {}, "leaves fewer than 2 columns of gas"),
    ({"wall_height": 3.0}, {}, "wall_height = 3.0 is below the box side"),
    ({"wall_height": 5000.0}, {}, "rows of side wall above the box (more than 10000)"),
    ({"spacing": -0.1}, {}, "spacing = -0.1: must be > 0"),
    ({"wall_rows": 2.5}, {}, "wall_rows = 2.5 (float): expected an integer"),
    ({"height": 3.0}, {}, "unknown key 'height'"),
    ({"spacing": 1e-4}, {}, "lattice intervals per axis (more than 10000)"),
    ({}, {"scene": {"name": "box", "dimension": 3, "end_time": 1.0}},
     "kind 'freeedge_box' is two-dimensional: set [scene] dimension = 2"),
    ({}, {"boundaries": {"periodic": ["x"]}}, "set periodic = []"),
])
def test_bad_input_is_one_line_naming_the_key(setup, other, words):
    raw = {
        "scene": {"name": "box", "dimension": 2, "end_time": 10.0},
        "kernel": {"h": 0.2, "scheme": "sph"},
        "setup": {"kind": "freeedge_box", "spacing": 0.2, "mass": 4.8e-4, **setup},
        **other,
    }
    with pytest.raises(SceneError) as err:
        resolve(raw)
    assert words in str(err.value) and "\n" not in str(err.value)


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    out = {}
    for scheme in QUICK:
        d = tmp_path_factory.mktemp(f"box_{scheme}")
        sets = ["kernel.scheme=gasper", "kernel.self_term=volume"] \
            if scheme == "gasper_volume" else [f"kernel.scheme={scheme}"]
        scene = load_scene(SCENE, "quick", sets)
        with open(os.devnull, "w") as quiet:
            run_scene(scene, str(d / "run"), progress=False, stream=quiet)
        out[scheme] = (scene, d / "run")
    return out


@pytest.mark.parametrize("scheme", list(QUICK))
def test_quick_box_energy_drift_and_front(quick_runs, scheme):
    # given the quick box run with this scheme, to T = 2000
    scene, run = quick_runs[scheme]
    s = box_summary(run)
    assert s["end_time"] == 2000.0 and s["e0"] == pytest.approx(1.9188e-5, rel=1e-12)
    # then the mean specific total energy drifts by the measured amount, within the factor
    ref = QUICK[scheme]
    lo, hi = sorted((ref["drift"] / DRIFT_FACTOR, ref["drift"] * DRIFT_FACTOR))  # either sign
    assert lo <= s["drift"] <= hi
    # and the free front has risen to the measured height
    assert s["front_end"] == pytest.approx(ref["front"], rel=FRONT_TOLERANCE)
    assert front_history(run)["front"][0] == pytest.approx(4.8, abs=1e-12)


@pytest.mark.parametrize("scheme", list(QUICK))
def test_quick_box_fixed_rows_do_not_move(quick_runs, scheme):
    # given the quick run's first and last snapshots
    _, run = quick_runs[scheme]
    snaps = sorted(f for f in os.listdir(run) if f.startswith("snapshot_"))
    first = fixed_particles(read_snapshot(run / snaps[0]))
    last = fixed_particles(read_snapshot(run / snaps[-1]))
    # then the wall particles are where they started, at rest, to the last bit
    assert len(first["ids"]) == 2 * 2 * 25 + 2 * 21
    assert np.array_equal(first["ids"], last["ids"])
    assert np.array_equal(first["position"], last["position"])
    assert not last["velocity"].any()


def _cli_run(nranks, out):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "psph.cli", "run", str(SCENE), "--preset", "quick",
           "--steps", str(BITWISE_STEPS), "--out", str(out), "--quiet", "--overwrite"]
    if nranks > 1:
        cmd = [MPIRUN, "-n", str(nranks), "--oversubscribe"] + cmd
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    snaps = sorted(f for f in os.listdir(out) if f.startswith("snapshot_"))
    return read_snapshot(os.path.join(out, snaps[-1]))


@pytest.mark.skipif(MPIRUN is None, reason="no mpirun")
def test_quick_box_is_bitwise_the_same_on_1_and_2_ranks(tmp_path):
    # given `psph run jobs/freeedge_box.toml --preset quick --steps 150` on 1 and 2 ranks
    # (t = 740: the front has risen 2.5 above the box, past the first ORB cut's box
    # edges, where a domain box that ended at the box top lost ghosts on 2 ranks)
    one, two = _cli_run(1, tmp_path / "p1"), _cli_run(2, tmp_path / "p2")
    # then every particle's final state, matched by id, is the same to the last bit
    assert one.step == two.step == BITWISE_STEPS and one.time == two.time
    assert np.percentile(one["position"][~one["fixed"].astype(bool), 1], 99) > 6.5
    order1, order2 = np.argsort(one["ids"]), np.argsort(two["ids"])
    for name in ("ids", "position", "velocity", "density", "internal_energy", "fixed"):
        assert np.array_equal(one[name][order1], two[name][order2]), name


def test_analysis_of_a_directory_that_is_not_a_run_says_so(tmp_path):
    # given an empty directory
    with pytest.raises(FileNotFoundError, match="statistics file .* not found"):
        box_summary(tmp_path)
    # and one with statistics but no snapshots
    (tmp_path / "statistics.csv").write_text("step,time,mass,total,potential\n")
    with pytest.raises(ValueError, match="has no statistics lines"):
        box_summary(tmp_path)
    with pytest.raises(ValueError, match="no snapshot_\\*.h5 in"):
        front_history(tmp_path)
