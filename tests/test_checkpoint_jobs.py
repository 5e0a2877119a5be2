"""The batch scripts' resume decision, and a whole segmented mpirun job.

Given a run directory in each state, the decision is run / restart / resume /
done; a restart moves the earlier outputs into a dated previous-* directory
and deletes nothing.  Given jobs/run_disc_mpirun.sh on a tiny scene with segments of a few
the first segment stopped by SIGUSR1 at step 150 (a test hook: wall-time
limits are unreliable on a loaded machine), it resumes from its checkpoint,
finishes, and ends bit for bit where a straight run ends.
"""
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from psph.io.checkpoint import list_checkpoints, read_checkpoint

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MPIRUN = shutil.which("mpirun")
LATTICE = """
[scene]
name = "lattice2d"
dimension = 2
end_time = 1.0e6
statistics_every = 50
[kernel]
type = "cubic"
h = 0.08
[boundaries]
periodic = ["x", "y"]
[checkpoint]
every_steps = 200
keep = 2
[setup]
kind = "lattice"
n_per_axis = 12
jitter = 0.3
velocity = [0.3, -0.2, 0.0]
"""


def decision(run_dir):
    r = subprocess.run(["bash", "-c", f'source "{ROOT}/jobs/resume_decision.sh"; '
                        f'psph_next_action "{run_dir}"'], capture_output=True, text=True)
    return r.stdout.strip()


def test_resume_decision(tmp_path):
    d = tmp_path / "run"
    assert decision(d) == "run"
    d.mkdir()
    assert decision(d) == "run"
    (d / "snapshot_0000.h5").write_bytes(b"")
    assert decision(d) == "restart"
    (d / "checkpoints").mkdir()
    (d / "checkpoints" / "checkpoint_0000000010.h5").write_bytes(b"")
    assert decision(d) == "restart"  # renamed but never given its checksum: incomplete
    (d / "checkpoints" / "checkpoint_0000000010.h5.sha256").write_text("x")
    assert decision(d) == "resume"
    (d / "finished").write_text("step 10")
    assert decision(d) == "done"


def bash(script):
    lib = os.path.join(ROOT, "jobs", "resume_decision.sh")
    return subprocess.run(["bash", "-c", f'set -euo pipefail; source "{lib}"; {script}'],
                          capture_output=True, text=True, timeout=30)


def test_run_args_reach_the_first_run_only(tmp_path):
    # given RUN_ARGS with a scene override
    env = 'RUN_ARGS="--set time.block_steps=true --set physics.alpha=0.5"; PRESET=quick; '
    # when the job library builds the commands of a fresh run and of a resume
    run = bash(env + 'psph_command run s.toml R; echo "${PSPH_CMD[*]}"')
    resume = bash(env + 'psph_command resume s.toml R; echo "${PSPH_CMD[*]}"')
    # then the run gets them after its preset, and the resume (scene from its checkpoint) not
    assert run.stdout.strip() == ("run s.toml --out R --progress-every 60 --preset quick "
                                  "--set time.block_steps=true --set physics.alpha=0.5"), run
    assert resume.stdout.strip() == "resume R --progress-every 60", resume


def test_restart_moves_the_earlier_outputs_aside(tmp_path):
    # given a run directory with output but no complete checkpoint, and an older set-aside
    d = tmp_path / "run"
    (d / "checkpoints").mkdir(parents=True)
    files = {"snapshot_0000.h5": b"snap 0", "snapshot_0001.h5": b"snap 1",
             "statistics.csv": b"step,time\n0,0.0\n", "scene.toml": b"[scene]\n",
             "checkpoints/checkpoint_0000000010.h5": b"incomplete"}
    for name, data in files.items():
        (d / name).write_bytes(data)
    (d / "previous-older").mkdir()
    (d / "previous-older" / "snapshot_0000.h5").write_bytes(b"older")
    assert decision(d) == "restart"
    # when the restart command is built
    r = bash(f'psph_command restart scene.toml "{d}"; printf "%s\\n" "${{PSPH_CMD[@]}}"')
    # then it says where the outputs went, and psph runs without --overwrite
    assert r.returncode == 0, r.stderr
    said, *cmd = r.stdout.splitlines()
    m = re.fullmatch(rf"\[psph job\] restart: the earlier outputs of {re.escape(str(d))} are "
                     rf"kept in {re.escape(str(d))}/(previous-\d{{8}}-\d{{6}}) \(nothing deleted\)",
                     said)
    assert m, said
    assert cmd == ["run", "scene.toml", "--out", str(d), "--progress-every", "60"]
    # and every file is there, byte for byte, under previous-*; the older set-aside is untouched
    aside = d / m.group(1)
    assert sorted(os.listdir(d)) == sorted(["previous-older", m.group(1)])
    for name, data in files.items():
        assert (aside / name).read_bytes() == data, name
    assert (d / "previous-older" / "snapshot_0000.h5").read_bytes() == b"older"
    assert decision(d) == "run"
    # a second restart within the same second gets a directory of its own
    (d / "snapshot_0000.h5").write_bytes(b"second")
    r = bash(f'psph_command restart scene.toml "{d}"; psph_command restart scene.toml "{d}"')
    assert r.returncode == 0, r.stderr
    kept = [p for p in os.listdir(d) if p.startswith("previous-")]
    assert len(kept) == 4, kept
    assert sorted((d / p / "snapshot_0000.h5").read_bytes() for p in kept
                  if (d / p / "snapshot_0000.h5").exists()) == [b"older", b"second", b"snap 0"]


@pytest.mark.skipif(MPIRUN is None, reason="no mpirun")
def test_mpirun_job_restart_keeps_the_earlier_run(tmp_path):
    # given a run directory where an earlier run left snapshots and no checkpoint
    scene = tmp_path / "lattice.toml"
    scene.write_text(LATTICE)
    run = tmp_path / "run"
    run.mkdir()
    (run / "snapshot_0000.h5").write_bytes(b"earlier run")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               SCENE=str(scene), RUN_DIR=str(run), NP="2", SEGMENT="120", GRACE="10",
               MAX_SEGMENTS="3", MPIRUN=MPIRUN, MPIRUN_ARGS="--oversubscribe",
               PSPH=f"{sys.executable} -m psph.cli", PSPH_ARGS="--steps 20")
    r = subprocess.run(["bash", os.path.join(ROOT, "jobs", "run_disc_mpirun.sh")],
                       capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    # then the job restarts, finishes, and the earlier snapshot is kept, not deleted
    assert r.returncode == 0, r.stdout + r.stderr
    assert "segment 1: restart" in r.stdout and "segment 2: done" in r.stdout, r.stdout
    kept = [p for p in os.listdir(run) if p.startswith("previous-")]
    assert len(kept) == 1 and (run / kept[0] / "snapshot_0000.h5").read_bytes() == b"earlier run"
    assert (run / "finished").read_text().startswith("step 20 ")


@pytest.mark.skipif(MPIRUN is None, reason="no mpirun")
def test_segmented_mpirun_job_finishes_bitwise(tmp_path):
    scene = tmp_path / "lattice.toml"
    scene.write_text(LATTICE)
    run = tmp_path / "run"
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               SCENE=str(scene), RUN_DIR=str(run), NP="2", SEGMENT="150", GRACE="30",
               MAX_SEGMENTS="40", MPIRUN=MPIRUN, MPIRUN_ARGS="--oversubscribe",
               PSPH=f"{sys.executable} -m psph.cli", PSPH_ARGS="--steps 400",
               PSPH_TEST_SIGNAL_AT_STEP="150")
    r = subprocess.run(["bash", os.path.join(ROOT, "jobs", "run_disc_mpirun.sh")],
                       capture_output=True, text=True, timeout=240, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "segment 2: resume" in r.stdout, r.stdout + r.stderr
    assert "stopped by SIGUSR1 at step 150" in r.stdout
    assert (run / "finished").read_text().startswith("step 400 ")
    straight = tmp_path / "straight"
    subprocess.run([sys.executable, "-m", "psph.cli", "run", str(scene), "--out", str(straight),
                    "--steps", "400", "--quiet"], check=True, capture_output=True, timeout=120)
    a, b = (read_checkpoint(list_checkpoints(str(d / "checkpoints"))[-1]) for d in (run, straight))
    assert (a.step, a.time, a.dt) == (b.step, b.time, b.dt)
    oa, ob = np.argsort(a.arrays["ids"]), np.argsort(b.arrays["ids"])
    for k in a.arrays:
        assert a.arrays[k][oa].tobytes() == b.arrays[k][ob].tobytes(), k
