"""The batch scripts' resume decision, and a whole segmented mpirun job.

Given a run directory in each state, the decision is run / restart / resume /
done.  Given jobs/run_disc_mpirun.sh on a tiny scene with segments of a few
the first segment stopped by SIGUSR1 at step 150 (a test hook: wall-time
limits are unreliable on a loaded machine), it resumes from its checkpoint,
finishes, and ends bit for bit where a straight run ends.
"""
import os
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
