"""psph resume --set: output cadences may change on resume, the physics may not.

Given a run stopped at step 20, when it is resumed with a new checkpoint
cadence and statistics cadence, then the particles at step 40 are bitwise those
of a straight run (the cadences do not touch the physics) and the new
cadences are what the resumed part writes; when it is resumed with a new
snapshot interval, snapshots land on the new times; any other key is refused
in one line naming the allowed keys, and nothing in the run directory changes.
"""
import os

import h5py
import pytest

from psph.cli import main
from psph.io.checkpoint import list_checkpoints, read_checkpoint
from psph.io.statistics import read_statistics
from psph.run import resume_run, run_scene
from psph.scene import SceneError, load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sod(*overrides):
    return load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick", overrides)


def checkpoints(run_dir):
    return list_checkpoints(os.path.join(run_dir, "checkpoints"))


def test_new_cadences_leave_the_particles_bitwise_those_of_a_straight_run(tmp_path):
    sc = sod("scene.statistics_every=5", "checkpoint.every_steps=0")
    straight, split = str(tmp_path / "straight"), str(tmp_path / "split")
    run_scene(sc, straight, steps=40, progress=False)
    run_scene(sc, split, steps=20, progress=False)
    resume_run(split, steps=40, progress=False,
               overrides=["checkpoint.every_steps=7", "scene.statistics_every=10"])
    steps = [read_checkpoint(p, particles=False).step for p in checkpoints(split)]
    assert steps[-3:] == [28, 35, 40]          # every 7 steps from the resume on, and the end
    a, b = read_checkpoint(checkpoints(straight)[-1]), read_checkpoint(checkpoints(split)[-1])
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt)
    for k in a.arrays:
        assert a.arrays[k].tobytes() == b.arrays[k].tobytes(), k
    lines = read_statistics(os.path.join(split, "statistics.csv"))["step"]
    assert lines == [0, 5, 10, 15, 20, 30, 40]
    assert "every_steps = 7" in b.scene_text      # the checkpoints carry the new cadence


def test_a_new_snapshot_interval_counts_from_the_checkpoint(tmp_path, capsys):
    sc = sod("scene.snapshot_interval=1.0", "scene.end_time=3.0")
    run_dir = str(tmp_path / "r")
    run_scene(sc, run_dir, end_time=1.0, progress=False)
    resume_run(run_dir, end_time=2.0, progress=False, overrides=["scene.snapshot_interval=0.25"])
    assert "resume changes scene.snapshot_interval: 1.0 -> 0.25" in capsys.readouterr().err
    times = []
    for name in sorted(f for f in os.listdir(run_dir) if f.startswith("snapshot_")):
        with h5py.File(os.path.join(run_dir, name), "r") as f:
            times.append(float(f["Header"].attrs["Time"][0]))
    assert times == pytest.approx([0.0, 1.0, 1.25, 1.5, 1.75, 2.0], abs=1e-12)


def test_a_physics_key_is_refused_and_the_run_is_untouched(tmp_path, capsys):
    run_dir = str(tmp_path / "r")
    run_scene(sod(), run_dir, steps=10, progress=False)
    before = sorted(os.listdir(run_dir)), sorted(os.listdir(os.path.join(run_dir, "checkpoints")))
    with pytest.raises(SceneError, match="only output cadences can change on resume "
                       r"\(scene.snapshot_interval, .*checkpoint.keep\)"):
        resume_run(run_dir, steps=20, progress=False, overrides=["kernel.h=0.1"])
    assert main(["resume", run_dir, "--steps", "20", "--set", "eos.gamma=1.4"]) != 0
    err = capsys.readouterr().err
    assert "psph resume --set 'eos.gamma=1.4': only output cadences" in err
    assert "Traceback" not in err
    assert (sorted(os.listdir(run_dir)),
            sorted(os.listdir(os.path.join(run_dir, "checkpoints")))) == before
