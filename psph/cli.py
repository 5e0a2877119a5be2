"""Command line: ``psph run | resume | compare | info | xdmf | plot | report | bench [step | tradeoff | scaling]``.

Errors the user can fix (a bad scene, a missing file, an unwritable output
directory) print one line, ``psph: error: ...``, and exit with status 2.
Under MPI any error, on any rank, is printed once and ends every rank
(``MPI_Abort``, status 2) instead of leaving the others waiting in a collective
call: see :func:`_end_every_rank` and docs/cluster.md.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import sys
import time
import traceback


def _world_size() -> int:
    for var in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS"):
        if var in os.environ:
            return int(os.environ[var])
    return 1


def _world_rank() -> int:
    for var in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK", "MPI_LOCALRANKID"):
        if var in os.environ:
            return int(os.environ[var])
    return 0


#: how long a rank other than 0 waits for rank 0 to report an error that every
#: rank raised the same way (rank 0 prints it and ends the job first)
SAME_ERROR_GRACE_S = 5.0


def _end_every_rank(exc, same_on_every_rank=False, text=None):
    """Under MPI: print ``exc`` once, then ``MPI_Abort`` every rank (exit status 2).

    A rank that returned normally would wait in ``MPI_Finalize`` (or in the
    collective call its partners are in) for ranks that never come: the job
    would hang until its wall time.  An error that every rank raises the same
    way (a bad scene, or one the ranks agreed on: ``exc.on_every_rank``) is
    printed by rank 0; any other by the rank that raised it, naming the rank.
    """
    from mpi4py import MPI  # initialises MPI when the error came first: Abort needs it

    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    if rank != 0 and (same_on_every_rank or getattr(exc, "on_every_rank", False)):
        time.sleep(SAME_ERROR_GRACE_S)  # rank 0 says it and ends the job meanwhile
    where = f" (rank {rank})" if rank else ""
    print(f"psph: error{where}: {exc if text is None else text}", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    comm.Abort(2)


def _count(text: str) -> int:
    n = int(text)
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be a step number >= 0, got {n}")
    return n


def _time(text: str) -> float:
    t = float(text)
    if not (t > 0 and math.isfinite(t)):
        raise argparse.ArgumentTypeError(f"must be a positive finite time, got {text}")
    return t


def _seconds(text: str) -> float:
    try:
        s = float(text)
    except ValueError:
        s = float("nan")
    if not (s > 0 and math.isfinite(s)):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}"
                                         " (--quiet turns the progress lines off)")
    return s


def _progress(args):
    """False (--quiet) or the seconds between progress lines off a terminal."""
    return False if args.quiet else args.progress_every


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="psph", description="SPH, ASPH and GASPHER gas dynamics")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene file")
    r.add_argument("scene", help="TOML scene file, e.g. jobs/sod_a.toml")
    r.add_argument("--out", help="output directory (default runs/<scene name>/)")
    r.add_argument("--preset", help="apply the scene's [presets.NAME] overrides")
    r.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene key (repeatable), e.g. --set kernel.type=cubic")
    r.add_argument("--steps", type=_count, help="stop when the step counter reaches N")
    r.add_argument("--end-time", type=_time, help="override the scene's end time")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the snapshots of an earlier run in the output directory")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--progress-every", type=_seconds, default=10.0, metavar="SECONDS",
                   help="off a terminal (a batch log), one progress line every SECONDS "
                   "(default 10; jobs/ scripts use 60)")

    rs = sub.add_parser("resume", help="continue a run from its newest valid checkpoint",
                        description="Continue a run bit for bit, on any rank count.")
    rs.add_argument("target", help="run directory (newest valid checkpoint under "
                    "RUN_DIR/checkpoints/) or a checkpoint file")
    rs.add_argument("--steps", type=_count, help="stop when the step counter reaches N "
                    "(the same N as a straight run)")
    rs.add_argument("--end-time", type=_time,
                    help="override the end time (default: that of the run being resumed)")
    rs.add_argument("--out", help="output directory (default: the checkpoint's run directory)")
    rs.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="change an output cadence (repeatable): scene.snapshot_interval, "
                    "scene.statistics_every, checkpoint.every_steps, checkpoint.every_hours, "
                    "checkpoint.keep")
    rs.add_argument("--quiet", action="store_true", help="no progress bar")
    rs.add_argument("--progress-every", type=_seconds, default=10.0, metavar="SECONDS",
                    help="off a terminal (a batch log), one progress line every SECONDS "
                    "(default 10)")

    c = sub.add_parser("compare", help="compare a 1D shock-tube snapshot with the exact solution")
    c.add_argument("snapshot")
    c.add_argument("--out", help="PNG path (default: next to the snapshot)")
    c.add_argument("--window", nargs=2, type=float, metavar=("A", "B"),
                   help="x range of the error norms (default: around the waves)")

    i = sub.add_parser("info", help="summarise a snapshot or a checkpoint")
    i.add_argument("file")

    x = sub.add_parser("xdmf", help="XDMF for ParaView / VisIt: RUN_DIR/snapshots.xdmf",
                       description="Write an XDMF file that points into the HDF5 snapshots: "
                       "for a run directory, RUN_DIR/snapshots.xdmf (every snapshot, a time "
                       "series); for a snapshot, snapshot_NNNN.xdmf beside it.")
    x.add_argument("target", help="run directory (the --out of psph run) or a snapshot file")

    pl = sub.add_parser("plot", help="PNGs of a run's last snapshot into RUN_DIR/plots/",
                        description="A disc run gets the paper's Figs. 2-5 and a swiftsimio "
                        "surface-density map; a shock tube the psph compare plot.")
    pl.add_argument("run_dir", help="run directory (the --out of psph run)")
    pl.add_argument("--window", type=_time, metavar="DT",
                    help="disc rate window in code time (default: the last quarter of the run)")

    rp = sub.add_parser("report", help="a disc run's rates, slopes, spread and EEPR")
    rp.add_argument("run_dir", help="run directory (the --out of psph run)")
    rp.add_argument("--window", type=_time, metavar="DT",
                    help="rate window in code time (default: the last quarter of the run)")
    rp.add_argument("--json", nargs="?", const="", metavar="PATH",
                    help="also write the numbers as JSON (default PATH: RUN_DIR/report.json)")

    b = sub.add_parser("bench", help="pair-interaction throughput of the density and force loops",
                       description="Without a subcommand: the loop benchmark (docs/performance.md)."
                       " psph bench step: the whole step on a jittered periodic lattice.")
    b.add_argument("--quick", action="store_true", help="small problem sizes")
    b.add_argument("--out", default="benchmarks/results", help="directory for the results")
    bsub = b.add_subparsers(dest="bench_command")
    bs = bsub.add_parser("step", help="particle updates per second of the whole step",
                         description="Jittered periodic lattice of N particles, hydro with "
                         "Monaghan AV: particle updates per second, pairs per second of the "
                         "density and force passes, the share of the step outside them and "
                         "peak memory per particle; JSON into --out.")
    bs.add_argument("--dim", type=int, default=3, choices=(1, 2, 3), help="dimension (default 3)")
    bs.add_argument("--n", type=_positive_int, required=True,
                    help="particles, a perfect square / cube in 2D / 3D (e.g. 32768 = 32^3)")
    bs.add_argument("--kernel", default="gasper", help="registry kernel (default gasper)")
    bs.add_argument("--cutoff", type=_time, default=3.0, metavar="L",
                    help="truncation l of the Gaussian and GASPHER kernels in h (default 3; "
                    "the compact kernels keep their own support)")
    bs.add_argument("--steps", type=_positive_int, default=10,
                    help="steps timed after the warm-up step (default 10)")
    bs.add_argument("--neighbours", type=_time, metavar="NB",
                    help="mean neighbours inside the support, which sets h "
                    "(default 10 / 40 / 100 in 1D / 2D / 3D)")
    bs.add_argument("--fast", action="store_true",
                    help="the fast reproducibility mode (each pair once, fastmath; "
                    "[parallel] reproducibility = 'fast')")
    bs.add_argument("--out", dest="step_out", default=None, metavar="DIR",
                    help="directory for the JSON (default: bench's --out, benchmarks/results)")
    bt = bsub.add_parser("tradeoff", help="error figures against cost per kernel, l and h/dx",
                         description="For each kernel, cutoff l (Gaussian and GASPHER only) and "
                         "h/dx (and neighbour cap): Sod L1(rho), the linear sound speed in 1D and 3D, "
                         "the lattice density bias and the free-edge box's energy drift, against the 3D step's CPU time, neighbours and memory "
                         "per particle; tradeoff.csv, a sidecar .txt and Pareto plots into --out "
                         "(docs/tradeoff.md).")
    bt.add_argument("--quick", dest="tradeoff_quick", action="store_true",
                    help="tiny problems (seconds a point), written to tradeoff_quick.*")
    bt.add_argument("--kernels", nargs="+", metavar="K",
                    help="cubic quintic wendland_c2 wendland_c4 gaussian gasper gasper_paper "
                    "(default: all; gasper = volume self term, gasper_paper = the paper's form)")
    bt.add_argument("--cutoffs", nargs="+", type=_time, metavar="L",
                    help="truncation l of the Gaussian and GASPHER in h (default 2 3 4 6 8 10)")
    bt.add_argument("--h-over-dx", nargs="+", type=_time, metavar="R", dest="h_over_dx",
                    help="smoothing length over particle spacing (default 1 1.5 2 3)")
    bt.add_argument("--caps", nargs="+", type=int, metavar="K",
                    help="neighbour caps ([kernel] neighbour_cap; 0 = none, the default)")
    bt.add_argument("--out", dest="tradeoff_out", default=None, metavar="DIR",
                    help="directory for the CSV, .txt and plots (default: bench's --out, "
                    "benchmarks/results)")
    bt.add_argument("--img", default=None, metavar="DIR",
                    help="directory for the Pareto plots (default: the --out directory)")
    bc = bsub.add_parser("scaling", help="seconds per step and bytes per particle against N",
                         description="The psph bench step scene (3D) at each N, every run in a "
                         "fresh process: median CPU and wall seconds per step, peak memory per "
                         "particle, the exponent a of t ~ N^a fitted on log-log, where the "
                         "memory of the largest N goes; step_scaling.csv, a sidecar .txt and "
                         "a log-log plot into --out (docs/performance.md).")
    bc.add_argument("--quick", dest="scaling_quick", action="store_true",
                    help="N up to 1e5, written to step_scaling_quick.*")
    bc.add_argument("--kernels", nargs="+", metavar="K",
                    help="registry kernels (default: gasper cubic)")
    bc.add_argument("--sizes", nargs="+", type=_positive_int, metavar="N",
                    help="particle numbers, each rounded to the nearest cube (default 10000 "
                    "30000 100000 300000 1000000; --quick: up to 100000)")
    bc.add_argument("--steps", type=_positive_int, default=7,
                    help="steps timed per run after the warm-up step (default 7)")
    bc.add_argument("--repeats", type=_positive_int, default=1,
                    help="runs per point, interleaved over N (default 1)")
    bc.add_argument("--neighbours", type=_time, metavar="NB",
                    help="mean neighbours inside the support, which sets h (default 100)")
    bc.add_argument("--cutoff", type=_time, default=3.0, metavar="L",
                    help="truncation l of the Gaussian and GASPHER kernels in h (default 3)")
    bc.add_argument("--no-inventory", dest="inventory", action="store_false",
                    help="skip the memory inventory at the largest N")
    bc.add_argument("--out", dest="scaling_out", default=None, metavar="DIR",
                    help="directory for the CSV, .txt and plot (default: bench's --out, "
                    "benchmarks/results)")
    bc.add_argument("--img", default=None, metavar="DIR",
                    help="directory for the plot (default: the --out directory)")
    return p


def _positive_int(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


class _EarlyStop:
    """Remembers SIGTERM/SIGUSR1 arriving while psph starts up (imports, setup);
    the run loop's own handlers take the pending signal over (psph.run)."""

    signum = 0

    def __call__(self, signum, frame):
        self.signum = signum


def _catch_stop_signals_early():
    import signal

    early = _EarlyStop()
    old = {}
    for s in (signal.SIGTERM, signal.SIGUSR1):
        try:
            if signal.getsignal(s) == signal.SIG_DFL:
                old[s] = signal.signal(s, early)
        except ValueError:  # not the main thread (psph.cli.main called from a thread)
            pass
    return old


def _restore_signals(old):
    import signal

    for s, h in old.items():
        signal.signal(s, h)


def main(argv=None, comm=None) -> int:
    """``psph ARGV`` (default ``sys.argv[1:]``); returns the exit status.

    ``comm`` is the communicator to run on; default ``MPI_COMM_WORLD`` under
    mpirun, none on one rank.  One of size 1 is a serial run.  The rank tests
    run several rank counts side by side in one mpirun job, each on a
    sub-communicator (tests/mpirun_cli.py).
    """
    if comm is None:
        size, rank = _world_size(), _world_rank()
    else:
        size, rank = comm.Get_size(), comm.Get_rank()
    if size > 1 and rank != 0:
        # every rank parses the same arguments: rank 0 alone prints usage errors and --help
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            args = _parser().parse_args(argv)
    else:
        args = _parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)   # what a benchmark records
    args.size, args.comm = size, comm
    old = _catch_stop_signals_early() if args.command in ("run", "resume") else {}
    try:
        return _main(args)
    finally:
        _restore_signals(old)


def _main(args) -> int:
    from psph.io.checkpoint import CheckpointError
    from psph.io.snapshot import SnapshotError
    from psph.run import OutputError
    from psph.scene import SceneError
    from psph.simulation import SimulationError

    try:
        return _dispatch(args)
    except (SceneError, OutputError, SnapshotError, SimulationError, CheckpointError) as exc:
        if args.size > 1:
            _end_every_rank(exc, same_on_every_rank=isinstance(exc, SceneError))
        print(f"psph: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `psph info FILE | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("psph: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.size > 1:
            if isinstance(exc, OSError):  # a full disk, a permission: the message says it
                _end_every_rank(exc)
            traceback.print_exc()  # not the user's to fix: keep the traceback
            _end_every_rank(exc, text=f"{type(exc).__name__}: {exc}")
        raise


def _dispatch(args) -> int:
    if args.command == "run":
        return _run(args)
    if args.command == "resume":
        return _resume(args)
    if args.command == "compare":
        from psph.analysis.shocktube import compare_snapshot
        from psph.io.snapshot import SnapshotError
        try:
            text, _ = compare_snapshot(args.snapshot, args.out,
                                       tuple(args.window) if args.window else None)
        except ValueError as exc:  # not a shock tube, no scene, a bad window
            raise SnapshotError(f"cannot compare: {exc}") from None
        print(text)
        return 0
    if args.command == "info":
        from psph.io.info import snapshot_info
        problems = []
        print(snapshot_info(args.file, problems))
        if problems:  # summarised for the diagnosis, but not a file to use
            raise problems[0]
        return 0
    if args.command == "xdmf":
        from psph.io.xdmf import write_xdmf
        print(write_xdmf(args.target))
        return 0
    if args.command == "plot":
        from psph.analysis.disc_plots import plot_run
        print("\n".join(plot_run(args.run_dir, window=args.window)))
        return 0
    if args.command == "report":
        from psph.analysis.disc import disc_report, format_disc_report, write_report_json
        rep = disc_report(args.run_dir, window=args.window)
        print(format_disc_report(rep))
        if args.json is not None:
            path = args.json or os.path.join(args.run_dir, "report.json")
            print(f"json       {write_report_json(rep, path)}")
        return 0
    if args.command == "bench" and args.bench_command == "step":
        return _bench_step(args)
    if args.command == "bench" and args.bench_command == "tradeoff":
        return _bench_tradeoff(args)
    if args.command == "bench" and args.bench_command == "scaling":
        return _bench_scaling(args)
    if args.command == "bench":
        from psph.bench import run_loop_benchmark
        run_loop_benchmark(quick=args.quick, out_dir=args.out)
        return 0
    return 2


def _bench_step(args) -> int:
    from psph.bench_step import run_step_benchmark
    from psph.kernels import KERNELS
    from psph.scene import SceneError

    if args.kernel not in KERNELS:
        raise SceneError(f"--kernel {args.kernel!r}: accepted values are "
                         + ", ".join(map(repr, KERNELS)))
    run_step_benchmark(args.dim, args.n, args.kernel, args.cutoff, args.steps, args.neighbours,
                       args.step_out or args.out, "fast" if args.fast else "bitwise")
    return 0


def _bench_tradeoff(args) -> int:
    from psph.bench_tradeoff import TradeoffError, points, run_tradeoff
    from psph.scene import SceneError

    out = args.tradeoff_out or args.out
    try:
        points(args.kernels, args.cutoffs, args.h_over_dx, args.caps)  # bad arguments first
    except TradeoffError as exc:
        raise SceneError(str(exc)) from None
    run_tradeoff(args.kernels, args.cutoffs, args.h_over_dx, quick=args.quick or args.tradeoff_quick,
                 out_dir=out, img_dir=args.img or out, command=" ".join(["psph"] + args.argv),
                 caps=args.caps)
    return 0


def _bench_scaling(args) -> int:
    from psph.bench_scaling import (KERNELS, QUICK_SIZES, SIZES, ScalingError, check_arguments,
                                    run_scaling)
    from psph.scene import SceneError

    quick = args.quick or args.scaling_quick
    kernels = args.kernels or list(KERNELS)
    sizes = args.sizes or list(QUICK_SIZES if quick else SIZES)
    out = args.scaling_out or args.out
    try:
        check_arguments(kernels, sizes, args.steps, args.repeats, args.neighbours, args.cutoff)
    except ScalingError as exc:
        raise SceneError(str(exc)) from None
    run_scaling(kernels, sizes, args.steps, args.repeats, args.neighbours, args.cutoff,
                quick=quick, out_dir=out, img_dir=args.img or out, inventory=args.inventory,
                command=" ".join(["psph"] + args.argv))
    return 0


def _communicator(args):
    """The communicator of a run on more than one rank: main's ``comm``, else COMM_WORLD."""
    if args.comm is not None:
        return args.comm
    from mpi4py import MPI
    return MPI.COMM_WORLD


def _numba_cached() -> bool:
    """Whether the big loops' compiled code is in Numba's cache (psph/physics/__pycache__)."""
    import glob

    import psph.physics

    here = os.path.dirname(psph.physics.__file__)
    return bool(glob.glob(os.path.join(here, "__pycache__", "hydro.hydro_forces_kept*.nbi")))


def _run(args) -> int:
    from psph.run import run_scene
    from psph.scene import load_scene

    scene = load_scene(args.scene, args.preset, args.set)
    out = args.out or os.path.join("runs", scene.name)
    domain = None
    rank = 0
    if args.size > 1:
        from psph.decomposition.domain import MPIDomain
        domain = MPIDomain.for_scene(scene, _communicator(args))
        rank = domain.rank
    if rank == 0:
        print(f"psph: running {scene.name!r} ({scene.source}), kernel {scene.kernel.type}"
              + (f" (scheme {scene.kernel.scheme})" if scene.kernel.scheme != "none" else "")
              + (f", self term {scene.kernel.self_term}" if scene.kernel.type == "gasper"
                 else "")
              + f", "
              f"{scene.dim}D, -> {out}", file=sys.stderr)
        from psph.units import describe_units
        if describe_units(scene):
            print(describe_units(scene), file=sys.stderr)
        if not _numba_cached():
            print("psph: first run on this machine: Numba compiles the particle loops "
                  "(2-4 minutes on 2 cores, no progress line meanwhile); later runs load "
                  "them from the cache", file=sys.stderr)
    summary = run_scene(scene, out, steps=args.steps, end_time=args.end_time,
                        progress=_progress(args), overwrite=args.overwrite, domain=domain)
    if rank == 0:
        print(summary.text())
    return 0  # also when a signal stopped the run: the checkpoint is written


def _resume(args) -> int:
    from psph.run import resume_run

    comm = _communicator(args) if args.size > 1 else None
    from psph.run import NothingToDo
    try:
        summary = resume_run(args.target, steps=args.steps, end_time=args.end_time,
                             progress=_progress(args), out_dir=args.out, comm=comm,
                             overrides=args.set)
    except NothingToDo as done:
        if comm is None or comm.Get_rank() == 0:
            print(f"psph: {done}")
        return 0
    if comm is None or comm.Get_rank() == 0:
        print(summary.text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
