"""The statistics monitor: one CSV line every N steps, global sums (MPI reductions).

Columns, in order (``COLUMNS``):

- ``step, time, dt, n``: the clock and the global particle count
- ``mass, kinetic, thermal, potential, total``: E = kinetic + thermal + potential
- ``px, py, pz``: gas momentum; ``wall_px, wall_py, wall_pz``: momentum taken up by
  fixed (wall) particles; ``momentum_error``: |P - P0| / sum m|v| with
  P = p_gas + p_wall (for walls and gas at rest initially |P| / sum m|v|)
- ``lx, ly, lz``: angular momentum sum m r x v about the origin of the run's frame
- ``injected_mass, injected_energy, accreted_mass, accreted_energy, ejected_mass,
  ejected_energy``: cumulative open-system budget, from ``sim.counters``
- ``radiated_energy``: cumulative energy the disc thermodynamics removed (locally
  isothermal gas, cooling; psph.physics.thermal), negative where it heated
- ``energy_budget_error``: E - E0 - (E_in - E_out), E_out = accreted + ejected + radiated
- ``injected_count, accreted_count, ejected_count, merged_count``: cumulative
  particle counts (merged: merges done, each removing one particle)
- ``bound``: particles whose mechanical Jacobi energy v^2/2 + Phi_eff is below
  Phi_eff(L1) (binary), or with v^2/2 + Phi < 0 (point mass); n without gravity
- ``energy_error``: the same over |E0| + |E_in| (for a closed system (E - E0)/|E0|)
- ``energy_error_rate``: the paper's energy error propagator (dE/dt)/E (section
  6.3): the change of E - E_in + E_out since the previous line over the
  simulated time elapsed, divided by |E|
"""
from __future__ import annotations

import math
import os

import numpy as np

BUDGET = ("injected_mass", "injected_energy", "accreted_mass", "accreted_energy",
          "ejected_mass", "ejected_energy")

#: cumulative particle counts of the open boundaries and merging (``sim.counters``)
COUNTS = ("injected_count", "accreted_count", "ejected_count", "merged_count")

COLUMNS = ("step", "time", "dt", "n", "mass", "kinetic", "thermal", "potential", "total",
           "energy_error", "energy_error_rate", "px", "py", "pz",
           "wall_px", "wall_py", "wall_pz", "momentum_error", "lx", "ly", "lz") + BUDGET + (
           "energy_budget_error",) + COUNTS + ("bound", "radiated_energy")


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
    append : bool, default False
        Continue an existing file (resume) instead of starting a new one.
    """

    def __init__(self, path, every: int, rank: int = 0, append: bool = False):
        self.path = path
        self.every = int(every)
        self.rank = rank
        self.e0 = None
        self.last = None          # (time, E - E_in + E_out) of the previous line
        self.last_step = None     # step of the previous line
        self.p0 = None            # total momentum of the first line
        self.rows = []
        if path and rank == 0 and not append:
            with open(path, "w") as f:
                f.write(",".join(COLUMNS) + "\n")

    # -- checkpoint state ---------------------------------------------------
    def state(self) -> dict:
        d = {"every": self.every}
        if self.last_step is not None:
            d["last_step"] = self.last_step
        if self.p0 is not None:
            d["p0"] = np.asarray(self.p0, dtype=float)
        if self.e0 is not None:
            d["e0"] = self.e0
        if self.last is not None:
            d["last_time"], d["last_budget"] = self.last
        return d

    def restore(self, d: dict, step: int | None = None) -> None:
        """Take the state a checkpoint saved; with ``step``, drop the file's lines after it."""
        self.e0 = d.get("e0")
        self.last = (d["last_time"], d["last_budget"]) if "last_time" in d else None
        self.last_step = d.get("last_step")
        self.p0 = np.asarray(d["p0"], dtype=float) if "p0" in d else None
        if step is not None and self.path and self.rank == 0 and os.path.exists(self.path):
            truncate_statistics(self.path, step, int(d.get("every", self.every)),
                                self.last_step)

    def due(self, sim) -> bool:
        """Every ``every`` steps; with block steps, at the first synchronised state
        ``every`` or more (sub)steps after the last line."""
        if getattr(sim, "block", None) is not None:
            return sim.synchronised and (self.last_step is None
                                         or sim.step_count - self.last_step >= self.every)
        return sim.step_count % self.every == 0

    def record(self, sim) -> dict:
        t = sim.totals()
        c = getattr(sim, "counters", {}) or {}
        budget = {k: float(c.get(k, 0.0)) for k in BUDGET}
        e_in = budget["injected_energy"]
        radiated = float(c.get("radiated_energy", 0.0))
        e_out = budget["accreted_energy"] + budget["ejected_energy"] + radiated
        if self.e0 is None:
            self.e0 = t["total"] - e_in + e_out
        open_err = t["total"] - self.e0 - (e_in - e_out)
        scale = abs(self.e0) + abs(e_in)
        err = open_err / scale if scale else 0.0
        b = t["total"] - e_in + e_out
        rate = 0.0
        if self.last is not None and sim.time > self.last[0] and t["total"]:
            rate = (b - self.last[1]) / (sim.time - self.last[0]) / abs(t["total"])
        self.last = (sim.time, b)
        self.last_step = sim.step_count
        mscale = float(sum(t["momentum_scale"]))
        if self.p0 is None:
            self.p0 = np.array(t["momentum"], dtype=float)
        dp = np.asarray(t["momentum"]) - self.p0
        perr = float(math.sqrt(float(np.dot(dp, dp)))) / mscale if mscale else 0.0
        lx, ly, lz = angular_momentum(sim)
        row = {
            "step": sim.step_count, "time": sim.time, "dt": sim.dt, "n": t["n"],
            "mass": t["mass"], "kinetic": t["kinetic"], "thermal": t["thermal"],
            "potential": t["potential"], "total": t["total"], "energy_error": err,
            "energy_error_rate": rate,
            "px": t["momentum_gas"][0], "py": t["momentum_gas"][1], "pz": t["momentum_gas"][2],
            "wall_px": sim.wall_impulse[0], "wall_py": sim.wall_impulse[1],
            "wall_pz": sim.wall_impulse[2], "momentum_error": perr,
            "lx": lx, "ly": ly, "lz": lz, **budget, "energy_budget_error": open_err,
            **{k: int(c.get(k, 0)) for k in COUNTS},
            "bound": t["bound"] if getattr(sim, "term", None) and sim.term("gravity") else t["n"],
            "radiated_energy": radiated,
        }
        self.rows.append(row)
        if self.path and self.rank == 0:
            append_line(self.path, ",".join(_fmt(row[c]) for c in COLUMNS) + "\n")
        return row


def append_line(path: str, line: str) -> None:
    """Append one line; on a full disk cut the file back to its earlier lines and raise
    :class:`psph.io.errors.WriteFailed` (one line naming the file and the space)."""
    from psph.io.errors import write_failed

    size = os.path.getsize(path) if os.path.exists(path) else 0
    try:
        with open(path, "a") as f:
            f.write(line)
    except OSError as exc:
        try:
            os.truncate(path, size)  # no part of the line stays behind
        except OSError:
            pass
        raise write_failed(path, exc, len(line)) from None


def angular_momentum(sim) -> np.ndarray:
    """Global sum m r x v (one reduction)."""
    s = sim.store
    local = np.sum(s["mass"][:, None] * np.cross(s["position"], s["velocity"]), axis=0) \
        if s.n else np.zeros(3)
    return sim.domain.sum(local)


def truncate_statistics(path: str, step: int, every: int, last_step: int | None = None) -> None:
    """Keep the header and the lines of steps < ``step`` (and ``step`` itself when the
    checkpoint's monitor had written it: ``last_step``; without it, when due).

    A resumed run continues from a checkpoint at ``step``; lines a killed run
    wrote after it, and the unscheduled last line of a run that stopped there,
    would otherwise be duplicated.
    """
    with open(path) as f:
        lines = f.readlines()
    keep = lines[:1]
    for line in lines[1:]:
        try:
            s = int(line.split(",", 1)[0])
        except ValueError:
            continue  # a line cut short by a kill
        if not line.endswith("\n"):
            continue
        at_step = s % every == 0 if last_step is None else s == last_step
        if s < step or (s == step and at_step):
            keep.append(line)
    tmp = path + ".tmp"
    try:
        with open(tmp, "w") as f:
            f.writelines(keep)
    except OSError as exc:
        from psph.io.errors import remove_quietly, write_failed

        remove_quietly(tmp)
        raise write_failed(tmp, exc, sum(map(len, keep))) from None
    os.replace(tmp, path)


def _fmt(v) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def read_statistics(path) -> dict:
    """Read a statistics.csv into column name -> list of floats.

    A file that is not one (a repeated or empty column name, a row with the
    wrong number of fields, a field that is not a number) raises ValueError
    naming the file, the line and the column.
    """
    if not os.path.exists(path):
        raise FileNotFoundError(f"statistics file {path!r} not found")
    with open(path) as f:
        header = f.readline().strip().split(",")
        repeated = sorted({c for c in header if header.count(c) > 1})
        if repeated or "" in header:
            what = f"repeats column(s) {', '.join(repeated)}" if repeated else "has an empty column name"
            raise ValueError(f"{path}: line 1 {what}: not a psph statistics file (its header "
                             f"is one line of distinct names: {', '.join(COLUMNS[:4])}, ...)")
        cols = {c: [] for c in header}
        for number, line in enumerate(f, start=2):
            fields = line.strip().split(",")
            if fields == [""]:
                continue
            if len(fields) != len(header):
                raise ValueError(f"{path}: line {number} has {len(fields)} fields, the header "
                                 f"{len(header)}: the file is truncated or not a psph statistics "
                                 "file")
            for c, v in zip(header, fields):
                try:
                    cols[c].append(float(v))
                except ValueError:
                    raise ValueError(f"{path}: line {number}, column {c!r}: {v!r} is not a "
                                     "number") from None
    return cols
