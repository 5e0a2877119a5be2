"""The statistics monitor: one CSV line every N steps (global sums).

Columns: step, time, dt, n, mass, kinetic, thermal, potential, total energy,
the relative energy error (E - E0)/|E0|, the paper's energy error propagator
(dE/dt)/E (section 6.3: the change of E since the previous line over the time
elapsed, divided by E), gas momentum, wall impulse and total momentum.
"""
from __future__ import annotations

import math
import os

COLUMNS = ("step", "time", "dt", "n", "mass", "kinetic", "thermal", "potential", "total",
           "energy_error", "energy_error_rate", "px", "py", "pz",
           "wall_px", "wall_py", "wall_pz", "momentum_error")


class StatisticsMonitor:
    """Appends one line of global totals every ``every`` steps (rank 0 writes).

    Parameters
    ----------
    path : str or None
        CSV file; None keeps the lines in memory only.
    every : int
        Cadence in steps.
    rank : int
        Only rank 0 writes.
    """

    def __init__(self, path, every: int, rank: int = 0, append: bool = False):
        self.path = path
        self.every = int(every)
        self.rank = rank
        self.e0 = None
        self.last = None
        self.rows = []
        if path and rank == 0 and not append:
            with open(path, "w") as f:
                f.write(",".join(COLUMNS) + "\n")

    def due(self, sim) -> bool:
        return sim.step_count % self.every == 0

    def record(self, sim) -> dict:
        t = sim.totals()
        if self.e0 is None:
            self.e0 = t["total"]
        err = (t["total"] - self.e0) / abs(self.e0) if self.e0 else 0.0
        rate = 0.0
        if self.last is not None and sim.time > self.last[0] and t["total"]:
            rate = (t["total"] - self.last[1]) / (sim.time - self.last[0]) / t["total"]
        self.last = (sim.time, t["total"])
        scale = float(sum(t["momentum_scale"]))
        perr = float(math.sqrt(sum(x * x for x in t["momentum"]))) / scale if scale else 0.0
        row = {
            "step": sim.step_count, "time": sim.time, "dt": sim.dt, "n": t["n"],
            "mass": t["mass"], "kinetic": t["kinetic"], "thermal": t["thermal"],
            "potential": t["potential"], "total": t["total"], "energy_error": err,
            "energy_error_rate": rate,
            "px": t["momentum_gas"][0], "py": t["momentum_gas"][1], "pz": t["momentum_gas"][2],
            "wall_px": sim.wall_impulse[0], "wall_py": sim.wall_impulse[1],
            "wall_pz": sim.wall_impulse[2], "momentum_error": perr,
        }
        self.rows.append(row)
        if self.path and self.rank == 0:
            with open(self.path, "a") as f:
                f.write(",".join(_fmt(row[c]) for c in COLUMNS) + "\n")
        return row


def _fmt(v) -> str:
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def read_statistics(path) -> dict:
    """Read a statistics.csv into column name -> list of floats."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"statistics file {path!r} not found")
    with open(path) as f:
        header = f.readline().strip().split(",")
        cols = {c: [] for c in header}
        for line in f:
            for c, v in zip(header, line.strip().split(",")):
                cols[c].append(float(v))
    return cols
