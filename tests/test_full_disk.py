"""A full disk is an ordinary error: a real, small file system (tmpfs) that fills up.

Given a run whose output directory is a 2 MB tmpfs, when a snapshot or a
checkpoint no longer fits, then psph prints one line naming the file, the space
needed and free, and `psph resume`; it exits with status 2; no temporary file
is left; the earlier snapshots and checkpoints are readable; and the run, moved
to a disk with room and resumed, ends bitwise where a straight run ends.
Serial and on 2 ranks (mpirun).  Mounting needs root: elsewhere the tests are
skipped with the reason.
"""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from psph.io.checkpoint import list_checkpoints, verify_checkpoint
from psph.io.snapshot import read_snapshot

PSPH = [sys.executable, "-m", "psph.cli"]

# 2500 particles: snapshots of 0.27 MB and checkpoints of 0.40 MB, so that the 2 MB
# file system holds the first snapshot and a few checkpoints, then fills up
LATTICE = """
[scene]
name = "lattice2d"
dimension = 2
end_time = 1.0
snapshot_interval = 0.02
statistics_every = 5
[kernel]
type = "cubic"
h = 0.02
[boundaries]
periodic = ["x", "y"]
[checkpoint]
every_steps = 5
[setup]
kind = "lattice"
n_per_axis = 50
jitter = 0.3
velocity = [0.3, -0.2, 0.0]
"""


@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        reason = f"cannot mount a 2 MB tmpfs here: {(r.stderr or r.stdout).strip()}"
        print(reason)
        pytest.skip(reason)
    yield mnt
    subprocess.run(["umount", str(mnt)], check=True)


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "lattice.toml"
    p.write_text(LATTICE)
    return str(p)


def leftovers(run):
    return [os.path.join(d, f) for d, _, fs in os.walk(run) for f in fs if ".tmp" in f]


def last_snapshot(run):
    return read_snapshot(os.path.join(run, sorted(f for f in os.listdir(run)
                                                  if f.startswith("snapshot_"))[-1]))


def check_failed_run(r, run):
    errors = [line for line in r.stderr.splitlines() if line.startswith("psph: error")]
    assert r.returncode == 2, r.stderr
    assert len(errors) == 1, r.stderr
    line = errors[0]
    assert line.startswith(f"psph: error: cannot write {run}/"), line
    assert "no space left on the device (needs about " in line and " free there)" in line, line
    assert line.endswith(f"with `psph resume {run}`"), line
    assert "Traceback" not in r.stderr and "Segmentation" not in r.stderr
    assert leftovers(run) == []
    read_snapshot(os.path.join(run, "snapshot_0000.h5"))  # the earlier files are intact
    done = list_checkpoints(os.path.join(run, "checkpoints"))
    assert done
    for p in done:
        verify_checkpoint(p)
    assert f"continue from {done[-1]} with" in line
    return done[-1]


def test_a_full_disk_in_a_serial_run_is_one_line_and_resumes_bitwise(small_disk, scene,
                                                                      tmp_path):
    run = str(small_disk / "run")
    r = subprocess.run(PSPH + ["run", scene, "--out", run, "--quiet"], capture_output=True,
                       text=True, timeout=120)
    newest = check_failed_run(r, run)
    # measured: the checkpoint of step 20 does not fit (0.40 MB needed, 0.32 MB free)
    assert newest.endswith("checkpoint_0000000015.h5")
    moved = str(tmp_path / "moved")
    shutil.copytree(run, moved)
    r = subprocess.run(PSPH + ["resume", moved, "--steps", "30", "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    straight = str(tmp_path / "straight")
    r = subprocess.run(PSPH + ["run", scene, "--out", straight, "--steps", "30", "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    a, b = last_snapshot(moved), last_snapshot(straight)
    assert a.step == b.step == 30
    for k in ("position", "velocity", "internal_energy", "density"):
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
def test_a_full_disk_on_two_ranks_is_one_line_and_every_rank_stops(small_disk, scene):
    run = str(small_disk / "run")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    r = subprocess.run(["mpirun", "--oversubscribe", "-n", "2"] + PSPH
                       + ["run", scene, "--out", run, "--quiet"], capture_output=True,
                       text=True, timeout=120, env=env)
    check_failed_run(r, run)
