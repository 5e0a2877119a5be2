"""Checkpoints: bitwise resume, integrity checks, retention (serial, in-process).

Given a run stopped at step N/2 and resumed to N, when it is compared with a
straight N-step run, then every particle field, the clock, the statistics
file and the final snapshot are identical to the last bit.
"""
import os
import shutil

import h5py
import pytest

from psph.cli import main
from psph.io.checkpoint import (CheckpointError, list_checkpoints, newest_valid_checkpoint,
                                read_checkpoint, verify_checkpoint)
from psph.run import resume_run, run_scene
from psph.scene import load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# a small periodic 2D gas shared by the checkpoint tests
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "scenes", "lattice2d.toml")) as _f:
    LATTICE = _f.read()


def scene_of(kind, tmp_path, *overrides):
    if kind == "sod":
        return load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick", overrides)
    path = tmp_path / "lattice.toml"
    path.write_text(LATTICE)
    return load_scene(path, None, overrides)


def final_checkpoint(run_dir):
    return read_checkpoint(list_checkpoints(os.path.join(run_dir, "checkpoints"))[-1])


def assert_same_state(a, b):
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt)
    assert a.wall_impulse.tobytes() == b.wall_impulse.tobytes()
    assert sorted(a.arrays) == sorted(b.arrays)
    for k in a.arrays:
        assert a.arrays[k].tobytes() == b.arrays[k].tobytes(), k


def snapshot_bytes(path):
    with h5py.File(path, "r") as f:
        return {k: ds[...].tobytes() for k, ds in f["PartType0"].items()}, \
            f["Header"].attrs["Time"].tobytes()


@pytest.mark.parametrize("kind", ["sod", "lattice"])
def test_resume_is_bitwise_identical_to_a_straight_run(kind, tmp_path):
    sc = scene_of(kind, tmp_path)
    straight, split = str(tmp_path / "straight"), str(tmp_path / "split")
    run_scene(sc, straight, steps=40, progress=False)
    first = run_scene(sc, split, steps=20, progress=False)
    assert first.steps == 20 and first.checkpoint.endswith("checkpoint_0000000020.h5")
    summary = resume_run(split, steps=40, progress=False)
    assert summary.steps == 40
    assert_same_state(final_checkpoint(straight), final_checkpoint(split))
    snaps = sorted(f for f in os.listdir(straight) if f.startswith("snapshot_"))
    assert snaps == sorted(f for f in os.listdir(split) if f.startswith("snapshot_"))
    for f in snaps:
        assert snapshot_bytes(os.path.join(straight, f)) == snapshot_bytes(os.path.join(split, f))
    with open(os.path.join(straight, "statistics.csv")) as a, \
            open(os.path.join(split, "statistics.csv")) as b:
        assert a.read() == b.read()


def test_checkpoint_holds_every_field_and_the_handler_state(tmp_path):
    sc = scene_of("sod", tmp_path)
    run_scene(sc, str(tmp_path / "r"), steps=10, progress=False)
    ck = final_checkpoint(str(tmp_path / "r"))
    assert {"position", "velocity", "acceleration", "du_dt", "density", "signal_speed",
            "ids", "fixed"} <= set(ck.arrays)
    assert ck.n_total == 501 and ck.step == 10 and ck.nranks == 1
    assert ck.handlers["snapshots"]["index"] == 1
    assert "e0" in ck.handlers["statistics"]
    assert ck.scene().to_dict()["setup"] == sc.to_dict()["setup"]
    assert ck.version


@pytest.fixture
def checkpointed_run(tmp_path):
    sc = scene_of("sod", tmp_path, "checkpoint.every_steps=5", "checkpoint.keep=2")
    run_dir = str(tmp_path / "r")
    run_scene(sc, run_dir, steps=30, progress=False)
    return run_dir


def test_keeps_the_last_k_checkpoints(checkpointed_run):
    names = [os.path.basename(p) for p in list_checkpoints(os.path.join(checkpointed_run,
                                                                         "checkpoints"))]
    assert names == ["checkpoint_0000000025.h5", "checkpoint_0000000030.h5"]


def test_truncated_checkpoint_is_refused_naming_file_and_reason(checkpointed_run):
    p = newest_valid_checkpoint(checkpointed_run)
    with open(p, "r+b") as f:
        f.truncate(os.path.getsize(p) // 2)
    with pytest.raises(CheckpointError, match="truncated") as exc:
        verify_checkpoint(p)
    assert p in str(exc.value)


def test_bit_flipped_checkpoint_is_refused_naming_file_and_reason(checkpointed_run):
    p = newest_valid_checkpoint(checkpointed_run)
    with h5py.File(p, "r") as f:
        where = f["Particles/velocity"].id.get_offset() + 1000
    with open(p, "r+b") as f:
        f.seek(where)
        b = f.read(1)
        f.seek(where)
        f.write(bytes([b[0] ^ 0x10]))
    with pytest.raises(CheckpointError, match="checksum") as exc:
        read_checkpoint(p)
    assert p in str(exc.value)


def test_checkpoint_without_its_checksum_file_is_refused(checkpointed_run):
    p = newest_valid_checkpoint(checkpointed_run)
    os.remove(p + ".sha256")
    with pytest.raises(CheckpointError, match="no checksum file"):
        verify_checkpoint(p)


def test_resume_skips_a_damaged_newest_checkpoint(checkpointed_run, tmp_path, capsys):
    ck = os.path.join(checkpointed_run, "checkpoints")
    newest = list_checkpoints(ck)[-1]
    with open(newest, "r+b") as f:
        f.truncate(1000)
    assert newest_valid_checkpoint(checkpointed_run).endswith("checkpoint_0000000025.h5")
    # the CLI refuses the damaged file itself with one line naming it, status 2
    assert main(["resume", newest, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert newest in err and "truncated" in err
    # and resumes the run directory from the older, valid one
    assert main(["resume", checkpointed_run, "--steps", "35", "--quiet"]) == 0
    assert "skipping" in capsys.readouterr().err


def test_resume_of_a_finished_run_can_go_further_in_time(tmp_path):
    # a straight run lands on the snapshot time 0.5 exactly as the shorter run lands on its end
    sc = scene_of("sod", tmp_path, "scene.end_time=0.5", "scene.snapshot_interval=0.5")
    straight, split = str(tmp_path / "a"), str(tmp_path / "b")
    run_scene(sc, straight, end_time=1.0, progress=False)
    run_scene(sc, split, progress=False)
    resume_run(split, end_time=1.0, progress=False)
    assert_same_state(final_checkpoint(straight), final_checkpoint(split))
    for f in ("snapshot_0001.h5", "snapshot_0002.h5"):
        assert snapshot_bytes(os.path.join(straight, f)) == snapshot_bytes(os.path.join(split, f))
    assert not os.path.exists(os.path.join(split, "snapshot_0003.h5"))


def test_a_run_directory_with_checkpoints_is_not_overwritten_silently(tmp_path):
    sc = scene_of("sod", tmp_path)
    run_scene(sc, str(tmp_path / "r"), steps=2, progress=False)
    shutil.rmtree(tmp_path / "r" / "checkpoints")
    from psph.run import OutputError
    with pytest.raises(OutputError, match="psph resume"):
        run_scene(sc, str(tmp_path / "r"), steps=2, progress=False)
