"""`psph ...` on several rank counts: in a subprocess, or side by side in one mpirun job.

:func:`psph` runs one command line in its own process (under mpirun for more
than one rank).  :func:`psph_phases` runs many in ONE ``mpirun`` job: this
file, run as a script on every rank, splits MPI_COMM_WORLD phase by phase into
sub-communicators and calls ``psph.cli.main(argv, comm=sub)`` on each, so that
a rank test pays the start-up of its largest rank count once instead of that of
every run (most of a quick run's CPU time is start-up: imports and loading the
compiled loops, about 1.4 s a rank).  A sub-communicator of size 1 is a serial
run, as ``psph`` without mpirun.  Any failure ends the whole job (MPI_Abort),
and its error is in the assertion message.
"""
import json
import os
import shutil
import subprocess
import sys
import time

MPIRUN = shutil.which("mpirun")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _env():
    return dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                OMPI_MCA_rmaps_base_oversubscribe="1")


def psph(nranks, args, timeout=600):
    """Run ``psph ARGS --quiet`` on ``nranks`` ranks from the repository root; assert it succeeded."""
    cmd = [sys.executable, "-m", "psph.cli", *args, "--quiet"]
    if nranks > 1:
        cmd = [MPIRUN, "-n", str(nranks), "--oversubscribe"] + cmd
    done = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]


def psph_phases(phases, timeout=600):
    """Run ``psph ARGS --quiet`` for every ``(nranks, args)`` of every phase, in one mpirun job.

    ``phases`` is a list of phases, each a list of ``(nranks, args)`` that run side by
    side on consecutive ranks; a phase starts when the one before it has ended on
    every rank (a later run may resume an earlier one).  The job has as many ranks
    as the largest phase; ranks a phase leaves out wait without spinning.

    Put a 1-rank run alone in the first phase: on a fresh clone it compiles the loops
    and fills the Numba cache, which every later rank loads.  Runs side by side in
    the first phase would each compile them and write the same cache files at once
    (the ASPH rank tests on a fresh clone: 87 s of CPU with the 1- and 2-rank runs
    side by side, 38 s with the 1-rank run first).
    """
    phases = [[(int(n), [str(a) for a in args]) for n, args in phase] for phase in phases]
    nranks = max(sum(n for n, _ in phase) for phase in phases)
    cmd = [sys.executable, os.path.abspath(__file__), json.dumps(phases)]
    if nranks > 1:
        cmd = [MPIRUN, "-n", str(nranks), "--oversubscribe"] + cmd
    done = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]


def _wait_for_every_rank(comm):
    """A barrier that sleeps: an idle rank must not take a core from the ranks still running."""
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(0.002)


def _run_phases(phases):
    sys.path.insert(0, ROOT)   # this repository's psph, as `python -m psph.cli` from ROOT
    from mpi4py import MPI

    from psph.cli import main

    world = MPI.COMM_WORLD
    rank = world.Get_rank()
    for phase in phases:
        color, argv, first = MPI.UNDEFINED, None, 0
        for n, args in phase:
            if first <= rank < first + n:
                color, argv = first, args + ["--quiet"]
            first += n
        sub = world.Split(color, rank)
        if argv is not None:
            try:
                status = main(argv, comm=sub)
            except BaseException:
                import traceback
                traceback.print_exc()
                status = 1
            if status != 0:
                print(f"mpirun_cli: `psph {' '.join(argv)}` on {sub.Get_size()} rank(s) "
                      f"exited {status}", file=sys.stderr, flush=True)
                world.Abort(1)
            sub.Free()
        _wait_for_every_rank(world)


if __name__ == "__main__":
    _run_phases(json.loads(sys.argv[1]))
