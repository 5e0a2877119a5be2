"""An error on one rank ends every rank (2-rank ``psph run`` subprocesses with timeouts).

Given a 2-rank run, when one rank fails -- an unwritable --out before the
first step, a SimulationError in the density pass of rank 1 only, an ENOSPC
in rank 1's snapshot write, a NaN on rank 1 -- then every rank has ended
within 30 s, the exit status is non-zero and the error is printed once.
Where every rank takes part in the failure (a NaN found by the per-step
reduction; a failure of every rank in the same step), the last good state is
checkpointed first and a resume from it is bitwise a straight run.
"""
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from psph.io.checkpoint import list_checkpoints, read_checkpoint, verify_checkpoint

MPIRUN = shutil.which("mpirun")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
pytestmark = pytest.mark.skipif(MPIRUN is None, reason="no mpirun")

#: every rank must have ended by then (psph's "within seconds", with room for
#: start-up on a loaded 2-core machine)
DEADLINE_S = 30.0



def psph(nranks, *args, fail=None):
    """Run psph on ``nranks``; returns (exit status, stderr, seconds).  Kills the whole
    process group (mpirun and every rank) if it is still running at the deadline."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    env.pop("PSPH_TEST_FAIL", None)
    if fail:
        env["PSPH_TEST_FAIL"] = fail
    cmd = [sys.executable, "-m", "psph.cli", *args]
    if nranks > 1:
        cmd = [MPIRUN, "-n", str(nranks), "--oversubscribe"] + cmd
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _, err = proc.communicate(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        pytest.fail(f"still running after {DEADLINE_S} s: {err[-2000:]}")
    return proc.returncode, err, time.monotonic() - t0


def errors(stderr):
    return [line for line in stderr.splitlines() if line.startswith("psph: error")]


def only_error(stderr):
    """The one error line of a run that must print exactly one."""
    lines = errors(stderr)
    assert len(lines) == 1, stderr
    return lines[0]


def test_unwritable_out_before_the_first_step(scene_file):
    rc, err, seconds = psph(2, "run", scene_file, "--out", "/proc/nowrite", "--quiet")
    assert rc != 0 and seconds < DEADLINE_S
    assert errors(err) == ["psph: error: cannot create output directory '/proc/nowrite': "
                           "No such file or directory; choose another with --out DIR"], err


def test_bad_scene_seen_by_every_rank_is_printed_once(scene_file, tmp_path):
    rc, err, _ = psph(2, "run", scene_file, "--out", str(tmp_path / "run"),
                      "--set", "kernel.h=-1")
    assert rc != 0
    assert errors(err) == [f"psph: error: {scene_file}: [kernel] h = -1.0: must be > 0"], err


def test_simulation_error_in_the_density_pass_of_one_rank(scene_file, tmp_path):
    run = str(tmp_path / "run")
    rc, err, seconds = psph(2, "run", scene_file, "--out", run, "--steps", "12", "--quiet",
                            fail="1:7:density")
    assert rc != 0 and seconds < DEADLINE_S
    # rank 0 is inside the step's ghost exchange: no collective checkpoint is possible,
    # and the message points at the newest one on disk (the cadence's step 4)
    assert errors(err) == [
        "psph: error (rank 1): PSPH_TEST_FAIL: injected failure in the density pass of step 7 "
        "on rank 1; the other ranks are still inside the step, so no checkpoint of the state "
        f"before it can be written; the newest checkpoint is {run}/checkpoints/"
        "checkpoint_0000000004.h5"], err
    verify_checkpoint(os.path.join(run, "checkpoints", "checkpoint_0000000004.h5"))


def test_full_disk_in_one_ranks_snapshot_write(scene_file, tmp_path):
    run = str(tmp_path / "run")
    rc, err, seconds = psph(2, "run", scene_file, "--out", run, "--steps", "30", "--quiet",
                            fail="1:7:snapshot")
    assert rc != 0 and seconds < DEADLINE_S
    line = only_error(err)
    m = re.fullmatch(r"psph: error \(rank 1\): \[Errno 28\] No space left on device "
                     r"\(PSPH_TEST_FAIL\): '(.+)'", line)
    assert m and m.group(1) == f"{run}/snapshot_0002.h5", line
    assert sorted(f for f in os.listdir(run) if f.startswith("snapshot_")) == \
        ["snapshot_0000.h5", "snapshot_0001.h5"]


def test_nan_on_one_rank_checkpoints_the_last_good_state(scene_file, tmp_path):
    run = str(tmp_path / "run")
    rc, err, seconds = psph(2, "run", scene_file, "--out", run, "--steps", "12", "--quiet",
                            fail="1:7:nan:velocity")
    assert rc != 0 and seconds < DEADLINE_S
    line = only_error(err)
    assert re.fullmatch(r"psph: error: non-finite velocity \[nan, \S+\] for particle id \d+ at "
                        r"\[\S+, \S+\] on rank 1 after step 7 \(t = \S+\); 1 particle\(s\) "
                        r"affected; the last good state \(step 6, t = \S+\) is in "
                        + re.escape(f"{run}/checkpoints/checkpoint_0000000006.h5: fix the "
                                    f"cause, then continue with `psph resume {run}`"),
                        line), line
    verify_checkpoint(os.path.join(run, "checkpoints", "checkpoint_0000000006.h5"))


def test_every_rank_failing_in_one_step_checkpoints_and_resumes_bitwise(scene_file, tmp_path):
    # given a failure of both ranks in the density pass of step 7
    run = str(tmp_path / "run")
    rc, err, seconds = psph(2, "run", scene_file, "--out", run, "--steps", "12", "--quiet",
                            fail="all:7:density")
    assert rc != 0 and seconds < DEADLINE_S
    # then the ranks agree, checkpoint step 6 together, and rank 0 alone reports it
    assert errors(err) == [
        "psph: error: rank 0: PSPH_TEST_FAIL: injected failure in the density pass of step 7 "
        "on rank 0 (and 1 other rank(s) failed too); the last good state (step 6, t = "
        f"{read_checkpoint(os.path.join(run, 'checkpoints', 'checkpoint_0000000006.h5')).time:.6g}"
        f") is in {run}/checkpoints/checkpoint_0000000006.h5: fix the cause, then continue with "
        f"`psph resume {run}`"], err
    # when it is resumed (on 1 rank) to step 12, it ends bitwise where a straight run ends
    rc, err, _ = psph(1, "resume", run, "--steps", "12", "--quiet")
    assert rc == 0, err
    straight = str(tmp_path / "straight")
    rc, err, _ = psph(1, "run", scene_file, "--out", straight, "--steps", "12", "--quiet")
    assert rc == 0, err
    a, b = (read_checkpoint(list_checkpoints(os.path.join(d, "checkpoints"))[-1])
            for d in (run, straight))
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt) and a.step == 12
    oa, ob = np.argsort(a.arrays["ids"]), np.argsort(b.arrays["ids"])
    for k in a.arrays:
        assert a.arrays[k][oa].tobytes() == b.arrays[k][ob].tobytes(), k


def test_time_step_collapse_on_two_ranks_checkpoints_and_names_the_particle(scene_file,
                                                                             tmp_path):
    # given the jittered lattice, whose time step shrinks as it settles, and dt_min = 0.0069
    run = str(tmp_path / "run")
    rc, err, seconds = psph(2, "run", scene_file, "--out", run, "--steps", "20", "--quiet",
                            "--set", "time.dt_min=0.0069", "--set", "scene.snapshot_interval=0")
    assert rc != 0 and seconds < DEADLINE_S
    # then both ranks stop in the same step (the step is global), checkpoint the state it
    # started from together, and rank 0 alone names the particle, its rank and the criterion
    line = only_error(err)
    m = re.match(r"psph: error: time step \S+ below \[time\] dt_min = 0.0069 after step (\d+) "
                 r"\(t = \S+\): the courant limit of particle id \d+ at \[\S+, \S+\]( on rank 1)? "
                 r"\(h = 0.08, signal speed \S+\) gives \S+; .* the last good state \(step (\d+), "
                 r"t = \S+\) is in (\S+): fix the cause", line)
    assert m, line
    assert int(m.group(3)) == int(m.group(1)) - 1
    verify_checkpoint(m.group(4))


def test_block_step_collapse_on_one_rank_checkpoints_on_both(tmp_path):
    # given the quick disc with block steps, in which every particle of rank 1 asks for a
    # step of 1e-300 once a step from 20 on ends inside a cycle: below the finest level
    # (the cycle / 2^52) the hierarchy can give.  (Before the level check was a global
    # decision, the rank that held the particle stopped alone and the run lost every
    # step since its last checkpoint: the h = 5e-3 disc lost 28 minutes so.)
    run = str(tmp_path / "run")
    rc, err, seconds = psph(2, "run", os.path.join(ROOT, "jobs", "disc_viscous.toml"),
                            "--preset", "quick", "--out", run, "--steps", "400", "--quiet",
                            "--set", "time.block_steps=true", fail="1:20:collapse")
    assert rc != 0 and seconds < DEADLINE_S
    # then both ranks stop at the opening of the next substep, before anything changed,
    # checkpoint the state it started from together, and one line names the particle
    line = only_error(err)
    m = re.fullmatch(r"psph: error: particle id \d+ at \[.+\] needs a time step 1e-300 at "
                     r"t = \S+, below the finest step of the block hierarchy \(\S+, the cycle / "
                     r"2\^52\): a time-step collapse; check the state near that particle; the last "
                     r"good state \(step (\d+), t = \S+\) is in (\S+): fix the cause, then continue "
                     + re.escape(f"with `psph resume {run}`"), line)
    assert m, line
    assert m.group(2) == f"{run}/checkpoints/checkpoint_{int(m.group(1)):010d}.h5"
    verify_checkpoint(m.group(2))
