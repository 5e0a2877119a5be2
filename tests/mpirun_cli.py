"""`psph ...` in a subprocess, under mpirun for more than one rank (the rank tests' runner)."""
import os
import shutil
import subprocess
import sys

MPIRUN = shutil.which("mpirun")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def psph(nranks, args, timeout=600):
    """Run ``psph ARGS --quiet`` on ``nranks`` ranks from the repository root; assert it succeeded."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [sys.executable, "-m", "psph.cli", *args, "--quiet"]
    if nranks > 1:
        cmd = [MPIRUN, "-n", str(nranks), "--oversubscribe"] + cmd
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
