"""A failing run ends with a checkpoint of its last good state (serial, in-process).

Given a small periodic 2D gas, when a step fails (a SimulationError raised in
its density pass, or a NaN or an inf in the state after it), then the run stops
with a diagnostic that names the particle, the field and the step, the
checkpoint of the state the failed step started from is on disk, and
``psph resume`` from it ends bit for bit where a straight run ends.  The
wall-clock checkpoint cadence is on by default (one hour).
"""
import math
import os
import re
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from psph.cli import main
from psph.guards import non_finite_state
from psph.io.checkpoint import (CheckpointWriter, file_sha256, list_checkpoints,
                                read_checkpoint, verify_checkpoint)
from psph.particles import ParticleStore
from psph.run import resume_run, run_scene
from psph.scene import load_scene
from psph.simulation import SimulationError



def checkpoints(run_dir):
    return [os.path.basename(p) for p in list_checkpoints(os.path.join(run_dir, "checkpoints"))]


def assert_bitwise_same(a, b):
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt)
    oa, ob = np.argsort(a.arrays["ids"]), np.argsort(b.arrays["ids"])
    assert sorted(a.arrays) == sorted(b.arrays)
    for k in a.arrays:
        assert a.arrays[k][oa].tobytes() == b.arrays[k][ob].tobytes(), k


def test_error_in_a_step_checkpoints_the_state_it_started_from(scene_file, tmp_path,
                                                               monkeypatch):
    # given a run whose density pass fails in step 7 (checkpoints every 4 steps)
    run = str(tmp_path / "run")
    monkeypatch.setenv("PSPH_TEST_FAIL", "0:7:density")
    with pytest.raises(SimulationError) as info:
        run_scene(load_scene(scene_file), run, steps=12, progress=False)
    monkeypatch.delenv("PSPH_TEST_FAIL")
    # then the error says what failed and where the last good state is
    text = str(info.value)
    assert text.startswith("PSPH_TEST_FAIL: injected failure in the density pass of step 7 "
                           "on rank 0; the last good state (step 6, t = ")
    assert text.endswith(f"is in {run}/checkpoints/checkpoint_0000000006.h5: fix the cause, "
                         f"then continue with `psph resume {run}`")
    # and that checkpoint (step 6, not only the cadence's step 4) is complete
    assert checkpoints(run) == ["checkpoint_0000000004.h5", "checkpoint_0000000006.h5"]
    verify_checkpoint(os.path.join(run, "checkpoints", "checkpoint_0000000006.h5"))
    assert not os.path.exists(os.path.join(run, "finished"))
    # when resumed to step 12, it ends bit for bit where a straight 12-step run ends
    resumed = resume_run(run, steps=12, progress=False)
    assert (resumed.start_step, resumed.steps) == (6, 12)
    straight = str(tmp_path / "straight")
    run_scene(load_scene(scene_file), straight, steps=12, progress=False)
    a, b = (read_checkpoint(list_checkpoints(os.path.join(d, "checkpoints"))[-1])
            for d in (run, straight))
    assert_bitwise_same(a, b)
    with open(os.path.join(run, "statistics.csv")) as f, \
            open(os.path.join(straight, "statistics.csv")) as g:
        assert f.read() == g.read()


@pytest.mark.parametrize("field", ["position", "velocity", "internal_energy", "acceleration"])
def test_nan_in_the_state_stops_the_run_with_a_diagnostic(scene_file, tmp_path, monkeypatch,
                                                          field):
    # given a run in which particle 0 of the store gets a NaN in FIELD after step 5
    # (a NaN in the acceleration would be dropped by next_dt's minimum: dt stays finite)
    run = str(tmp_path / "run")
    monkeypatch.setenv("PSPH_TEST_FAIL", f"0:5:nan:{field}")
    with pytest.raises(SimulationError) as info:
        run_scene(load_scene(scene_file), run, steps=12, progress=False)
    # then the run stops after step 5 and names the field, the particle, the step
    text = str(info.value)
    m = re.match(rf"non-finite {field} (\[nan, \S+\]|nan) for particle id (\d+) at \[(.+?)\] "
                 r"after step 5 \(t = \S+\); 1 particle\(s\) affected; the last good state "
                 r"\(step 4, t = \S+\) is in (\S+): fix the cause", text)
    assert m, text
    ck = read_checkpoint(m.group(4))
    assert ck.step == 4 and checkpoints(run)[-1] == "checkpoint_0000000004.h5"
    assert int(m.group(2)) in set(ck.arrays["ids"].tolist())
    # no statistics line and no snapshot holds the NaN state
    with open(os.path.join(run, "statistics.csv")) as f:
        assert all("nan" not in line for line in f)
    assert sorted(f for f in os.listdir(run) if f.startswith("snapshot_")) == ["snapshot_0000.h5"]


def test_non_finite_state_names_the_first_bad_particle():
    # given four particles, two with an infinite internal energy
    s = ParticleStore(4)
    s["ids"] = [10, 11, 12, 13]
    s["position"] = np.arange(12.0).reshape(4, 3)
    s["density"] = 1.0
    sim = SimpleNamespace(store=s, dim=2, step_count=9, time=0.25)
    assert non_finite_state(sim) == ""
    s["internal_energy"][[1, 3]] = [math.inf, -math.inf]
    # then the first of them is named, on its rank, with the count
    assert non_finite_state(sim, rank=3) == (
        "non-finite internal_energy inf for particle id 11 at [3, 4] on rank 3 after step 9 "
        "(t = 0.25); 2 particle(s) affected")
    # and values whose sum overflows are still finite
    s["internal_energy"][[1, 3]] = 1e308
    assert non_finite_state(sim) == ""


def test_cli_error_in_a_step_is_one_line_naming_the_checkpoint(scene_file, tmp_path,
                                                               monkeypatch, capsys):
    run = str(tmp_path / "run")
    monkeypatch.setenv("PSPH_TEST_FAIL", "0:3:density")
    rc = main(["run", scene_file, "--out", run, "--steps", "12", "--quiet"])
    # (the jittered lattice at h = 0.96 dx also gets the initial density warning)
    err = [x for x in capsys.readouterr().err.splitlines() if not x.startswith("psph: warning")]
    assert rc == 2
    assert err[1:] == [
        "psph: error: PSPH_TEST_FAIL: injected failure in the density pass of step 3 on rank 0; "
        "the last good state (step 2, t = "
        f"{read_checkpoint(os.path.join(run, 'checkpoints', 'checkpoint_0000000002.h5')).time:.6g}"
        f") is in {run}/checkpoints/checkpoint_0000000002.h5: fix the cause, then continue "
        f"with `psph resume {run}`"]


def test_wall_clock_checkpoints_are_on_by_default(scene_file, tmp_path):
    # given a scene without a [checkpoint] section
    p = tmp_path / "plain.toml"
    with open(scene_file) as f:
        p.write_text(f.read().replace("[checkpoint]\nevery_steps = 4\n", ""))
    scene = load_scene(str(p))
    # then it checkpoints every wall-clock hour and not by steps
    assert (scene.checkpoint.every_hours, scene.checkpoint.every_steps) == (1.0, 0)
    w = CheckpointWriter.for_scene(scene, str(tmp_path / "w"))
    assert not w.hours_due()
    w.last_wall -= 3599.0
    assert not w.hours_due()
    w.last_wall -= 1.0
    assert w.hours_due()


def test_the_step_loop_writes_the_wall_clock_checkpoints(scene_file, tmp_path):
    # given a cadence of 3.6 microseconds (every step is due) and no step cadence
    scene = load_scene(scene_file, None, ["checkpoint.every_steps=0",
                                          "checkpoint.every_hours=1e-9", "checkpoint.keep=10"])
    run = str(tmp_path / "run")
    run_scene(scene, run, steps=5, progress=False)
    assert checkpoints(run) == [f"checkpoint_{k:010d}.h5" for k in (1, 2, 3, 4, 5)]


def test_a_non_finite_state_to_start_from_is_refused(scene_file, tmp_path):
    # given a checkpoint whose velocities hold a NaN (and a matching checksum)
    run = str(tmp_path / "run")
    run_scene(load_scene(scene_file), run, steps=4, progress=False)
    path = list_checkpoints(os.path.join(run, "checkpoints"))[-1]
    with h5py.File(path, "r+") as f:
        v = f["Particles/velocity"]
        row = v[3]
        row[1] = np.nan
        v[3] = row
        victim = int(f["Particles/ids"][3])
    with open(path + ".sha256", "w") as f:
        f.write(f"{file_sha256(path)}  {os.path.basename(path)}\n")
    # when it is resumed, then the run stops before its first step and says why
    with pytest.raises(SimulationError) as info:
        resume_run(run, steps=8, progress=False)
    assert re.fullmatch(rf"the state the run starts from is not finite: non-finite velocity "
                        rf"\[\S+, nan\] for particle id {victim} at \[\S+, \S+\] after step 4 "
                        r"\(t = \S+\); 1 particle\(s\) affected", str(info.value)), info.value
    assert list_checkpoints(os.path.join(run, "checkpoints"))[-1] == path
