"""A checkpoint written on 2 ranks resumes on 1 and on 3 ranks with the same bits.

Runs ``mpirun`` in subprocesses (skipped where there is no mpirun).  Given a
2-rank run stopped at step 15, when it is resumed to step 30 on 1 and on 3
ranks, then every particle (matched by id) equals a straight serial 30-step run.
"""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from psph.io.checkpoint import list_checkpoints, read_checkpoint

MPIRUN = shutil.which("mpirun")
pytestmark = pytest.mark.skipif(MPIRUN is None, reason="no mpirun")

# a small periodic 2D gas shared by the checkpoint tests
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "scenes", "lattice2d.toml")) as _f:
    LATTICE = _f.read()
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")


def psph(nranks, *args):
    cmd = [sys.executable, "-m", "psph.cli", *args, "--quiet"]
    if nranks > 1:
        cmd = [MPIRUN, "-n", str(nranks), "--oversubscribe"] + cmd
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def by_id(run_dir):
    ck = read_checkpoint(list_checkpoints(os.path.join(run_dir, "checkpoints"))[-1])
    o = np.argsort(ck.arrays["ids"], kind="stable")
    return (ck.step, ck.time, ck.dt), {k: v[o].tobytes() for k, v in ck.arrays.items()}


def test_two_rank_checkpoint_resumes_on_one_and_three_ranks(tmp_path):
    scene = tmp_path / "lattice.toml"
    scene.write_text(LATTICE)
    psph(1, "run", str(scene), "--out", str(tmp_path / "serial"), "--steps", "30")
    two = tmp_path / "two"
    psph(2, "run", str(scene), "--out", str(two), "--steps", "15")
    assert read_checkpoint(list_checkpoints(str(two / "checkpoints"))[-1]).nranks == 2
    expect = by_id(str(tmp_path / "serial"))
    for n in (1, 3):
        d = tmp_path / f"on{n}"
        shutil.copytree(two, d)
        psph(n, "resume", str(d), "--steps", "30")
        assert by_id(str(d)) == expect, f"resumed on {n} ranks"
