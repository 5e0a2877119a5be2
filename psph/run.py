"""Run a scene: output directory, handlers, the step loop, the summary.

This is the Python API behind ``psph run``::

    from psph.scene import load_scene
    from psph.run import run_scene
    summary = run_scene(load_scene("jobs/sod_a.toml"), "runs/sod_a")
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field

from psph.io.output import SnapshotWriter
from psph.io.progress import Progress
from psph.io.statistics import StatisticsMonitor
from psph.simulation import Simulation


class OutputError(OSError):
    """The output directory cannot be used; the message says why and what to do."""


@dataclass
class RunSummary:
    out_dir: str
    steps: int
    time: float
    wall_seconds: float
    snapshots: list = field(default_factory=list)
    energy_error: float = 0.0
    momentum_error: float = 0.0
    n: int = 0

    def text(self) -> str:
        rate = self.steps / self.wall_seconds if self.wall_seconds > 0 else 0.0
        return (f"psph: done -- {self.steps} steps to t = {self.time:.6g} in "
                f"{self.wall_seconds:.1f} s ({rate:.0f} steps/s), {self.n} particles\n"
                f"  energy error (E - E0)/|E0| = {self.energy_error:.3e}, "
                f"momentum error = {self.momentum_error:.3e}\n"
                f"  output: {self.out_dir} ({len(self.snapshots)} snapshots, statistics.csv, "
                "scene.toml)")


def prepare_output_dir(out_dir: str, overwrite: bool = False) -> None:
    """Create the output directory; refuse to mix with or silently replace an earlier run."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output directory {out_dir!r}: {exc.strerror}; "
                          "choose another with --out DIR") from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise OutputError(f"output directory {out_dir!r} is not writable; "
                          "choose another with --out DIR")
    old = sorted(f for f in os.listdir(out_dir) if f.startswith("snapshot_") and f.endswith(".h5"))
    if old and not overwrite:
        raise OutputError(f"output directory {out_dir!r} already holds a run ({old[0]} ...); "
                          "pass --overwrite to replace it, or choose another with --out DIR")
    if overwrite:
        for f in old + ["statistics.csv"]:
            p = os.path.join(out_dir, f)
            if os.path.exists(p):
                os.remove(p)


def run_scene(scene, out_dir: str, steps: int | None = None, end_time: float | None = None,
              progress: bool = True, overwrite: bool = False, domain=None,
              stream=None) -> RunSummary:
    """Run a scene to its end time (or ``end_time``), or until the step counter reaches ``steps``."""
    rank = getattr(domain, "rank", 0)
    if rank == 0:
        prepare_output_dir(out_dir, overwrite)
        with open(os.path.join(out_dir, "scene.toml"), "w") as f:
            f.write(f"# resolved scene ({scene.source})\n" + scene.to_toml())
    if domain is not None and getattr(domain, "comm", None) is not None:
        domain.comm.Barrier()
    t_end = scene.scene.end_time if end_time is None else float(end_time)
    stream = stream or sys.stderr
    sim = Simulation(scene, domain=domain)
    snaps = SnapshotWriter(out_dir, scene.scene.snapshot_interval, sim.time)
    stats = StatisticsMonitor(os.path.join(out_dir, "statistics.csv"),
                              scene.scene.statistics_every, rank)
    bar = Progress(t_end, sim.time, steps, enabled=progress and rank == 0, stream=stream)
    wall0 = time.perf_counter()
    snaps.write(sim)
    row = stats.record(sim)
    while sim.time < t_end * (1 - 1e-12) and (steps is None or sim.step_count < steps):
        limit = min(t_end, snaps.time_limit()) - sim.time
        sim.step(limit)
        if stats.due(sim):
            row = stats.record(sim)
        if snaps.due(sim) and sim.time < t_end * (1 - 1e-12):
            snaps.write(sim)
        bar.update(sim.time, sim.step_count, f"dE/E {row['energy_error']:.1e}")
    if not stats.rows or stats.rows[-1]["step"] != sim.step_count:
        row = stats.record(sim)
    snaps.write(sim)
    bar.update(sim.time, sim.step_count, f"dE/E {row['energy_error']:.1e}", force=True)
    bar.close()
    return RunSummary(out_dir, sim.step_count, sim.time, time.perf_counter() - wall0,
                      list(snaps.paths), row["energy_error"], row["momentum_error"], row["n"])
