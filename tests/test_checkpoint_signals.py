"""Signals and kills on a real ``psph run`` process (subprocesses with timeouts).

Given a running job, when it gets SIGTERM (a batch system's pre-timeout
signal), then it writes a checkpoint, exits with status 0, and the resumed
run ends bit for bit where a straight run ends.  When it is SIGKILLed while
writing a checkpoint, the previous checkpoint stays valid and resumable.
"""
import os
import signal
import subprocess
import sys
import time

import pytest

from psph.io.checkpoint import list_checkpoints, newest_valid_checkpoint, read_checkpoint

PSPH = [sys.executable, "-m", "psph.cli"]

LATTICE = """
[scene]
name = "lattice2d"
dimension = 2
end_time = 1.0e6
statistics_every = 5
[kernel]
type = "cubic"
h = 0.08
[boundaries]
periodic = ["x", "y"]
[checkpoint]
every_steps = 10
[setup]
kind = "lattice"
n_per_axis = 12
jitter = 0.3
velocity = [0.3, -0.2, 0.0]
"""


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "lattice.toml"
    p.write_text(LATTICE)
    return str(p)


def psph(*args, timeout=120, env=None):
    return subprocess.run(PSPH + list(args), capture_output=True, text=True, timeout=timeout,
                          env=env)


def wait_for(cond, timeout=60.0):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError("condition not met")
        time.sleep(0.05)


def n_lines(path):
    if not os.path.exists(path):
        return 0
    with open(path) as f:
        return sum(1 for _ in f)


def final_arrays(run_dir):
    ck = read_checkpoint(list_checkpoints(os.path.join(run_dir, "checkpoints"))[-1])
    return ck, {k: v.tobytes() for k, v in ck.arrays.items()}


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGUSR1])
def test_signal_writes_a_checkpoint_exits_0_and_resume_is_bitwise(scene, tmp_path, signum):
    run = str(tmp_path / "run")
    proc = subprocess.Popen(PSPH + ["run", scene, "--out", run, "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: n_lines(os.path.join(run, "statistics.csv")) >= 4)  # stepping
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert f"stopped by {signal.Signals(signum).name}" in out
    ck, _ = final_arrays(run)
    stop = ck.step
    assert stop >= 10
    # resume to a later step and compare with a straight run to that step
    target = str(stop + 7)
    r = psph("resume", run, "--steps", target, "--quiet")
    assert r.returncode == 0, r.stderr
    straight = str(tmp_path / "straight")
    r = psph("run", scene, "--out", straight, "--steps", target, "--quiet")
    assert r.returncode == 0, r.stderr
    a, abytes = final_arrays(run)
    b, bbytes = final_arrays(straight)
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt) == (a.step, a.time, a.dt)
    assert a.step == stop + 7
    assert abytes == bbytes


def test_sigkill_while_writing_a_checkpoint_keeps_the_previous_one(scene, tmp_path):
    run = str(tmp_path / "run")
    marker = str(tmp_path / "writing")
    env = dict(os.environ, PSPH_TEST_PAUSE=f"checkpoint:2:{marker}")  # stall in the 2nd write
    proc = subprocess.Popen(PSPH + ["run", scene, "--out", run, "--quiet"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: os.path.exists(marker))
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    ckdir = os.path.join(run, "checkpoints")
    assert os.path.exists(os.path.join(ckdir, "checkpoint_0000000020.h5.tmp"))  # half written
    assert newest_valid_checkpoint(run).endswith("checkpoint_0000000010.h5")
    r = psph("resume", run, "--steps", "30", "--quiet")
    assert r.returncode == 0, r.stderr
    assert not any(f.endswith(".tmp") for f in os.listdir(ckdir))  # the leftover is removed
    straight = str(tmp_path / "straight")
    assert psph("run", scene, "--out", straight, "--steps", "30", "--quiet").returncode == 0
    assert final_arrays(run)[1] == final_arrays(straight)[1]
