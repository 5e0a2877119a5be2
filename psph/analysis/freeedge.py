"""The free-edge box (paper B3): energy drift and the free front, from a run's outputs.

Two figures of merit, as in the paper's Figs. B4 and B5:

- the mean specific total energy, E_tot / M = (kinetic + thermal) / mass over
  every particle (walls included: their internal energy takes part in the
  exchange with the gas, and they do not move, so the sum is what the scheme
  conserves; the box has no gravity), against time, read from
  ``statistics.csv``; its drift is E_tot/M (t) - E_tot/M (0).  The particles
  all have the same mass, so this is also the per-particle mean of
  v^2/2 + u that the paper plots.
- the height of the free front against time, read from the snapshots: the
  ``FRONT_PERCENTILE``-th percentile of the gas (not fixed) particles' y.  A
  high percentile rather than the maximum, so that the few particles that
  leave the front on their own (ballistic, ``isolated_particles``) do not set
  it; the maximum is reported beside it.
"""
from __future__ import annotations

import glob
import os

import numpy as np

from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics

__all__ = ["FRONT_PERCENTILE", "energy_history", "front_height", "front_history",
           "fixed_particles", "box_summary", "snapshot_paths"]

#: the front is this percentile of the gas particles' heights
FRONT_PERCENTILE = 99.0


def _statistics_path(run_dir) -> str:
    return os.path.join(os.fspath(run_dir), "statistics.csv")


def energy_history(run_dir) -> dict:
    """The mean specific total energy of a run against time (``statistics.csv``).

    Returns
    -------
    dict
        ``time``, ``specific_energy`` (E_tot / M) and ``drift`` (its change since
        the first line), numpy arrays; ``potential`` is the largest |potential
        energy| / M seen (0 for the box, which has no gravity).
    """
    cols = read_statistics(_statistics_path(run_dir))
    if not cols.get("time"):
        raise ValueError(f"{_statistics_path(run_dir)!r} has no statistics lines: the run "
                         "wrote none (statistics_every larger than its step count?)")
    t = np.asarray(cols["time"])
    mass = np.asarray(cols["mass"])
    e = np.asarray(cols["total"]) / mass
    return {"time": t, "specific_energy": e, "drift": e - e[0],
            "potential": float(np.max(np.abs(np.asarray(cols["potential"]) / mass)))}


def front_height(snap, percentile: float = FRONT_PERCENTILE) -> float:
    """The ``percentile``-th percentile of the gas particles' heights y (fixed ones left out)."""
    gas = ~np.asarray(snap["fixed"], dtype=bool)
    return float(np.percentile(snap["position"][gas, 1], percentile))


def snapshot_paths(run_dir) -> list:
    """The run's snapshots, in output order."""
    return sorted(glob.glob(os.path.join(os.fspath(run_dir), "snapshot_*.h5")))


def front_history(run_dir, percentile: float = FRONT_PERCENTILE) -> dict:
    """The free front's height against time, one value per snapshot.

    Returns
    -------
    dict
        ``time``, ``front`` (the percentile height), ``top`` (the highest gas
        particle), numpy arrays.
    """
    paths = snapshot_paths(run_dir)
    if not paths:
        raise ValueError(f"no snapshot_*.h5 in {os.fspath(run_dir)!r}: not a run directory")
    t, front, top = [], [], []
    for p in paths:
        snap = read_snapshot(p)
        gas = ~np.asarray(snap["fixed"], dtype=bool)
        t.append(snap.time)
        front.append(front_height(snap, percentile))
        top.append(float(snap["position"][gas, 1].max()))
    return {"time": np.array(t), "front": np.array(front), "top": np.array(top)}


def fixed_particles(snap) -> dict:
    """Positions and velocities of the fixed particles, sorted by id (for bitwise checks)."""
    fixed = np.asarray(snap["fixed"], dtype=bool)
    order = np.argsort(snap["ids"][fixed], kind="stable")
    return {"ids": snap["ids"][fixed][order], "position": snap["position"][fixed][order],
            "velocity": snap["velocity"][fixed][order]}


def box_summary(run_dir, percentile: float = FRONT_PERCENTILE) -> dict:
    """The headline figures of a box run: end time, energy drift at the end (absolute,
    and relative to the initial E_tot / M), largest |drift|, front height at the start
    and the end, and the step count."""
    e = energy_history(run_dir)
    f = front_history(run_dir, percentile)
    cols = read_statistics(_statistics_path(run_dir))
    return {
        "end_time": float(e["time"][-1]),
        "steps": int(cols["step"][-1]),
        "e0": float(e["specific_energy"][0]),
        "drift": float(e["drift"][-1]),
        "relative_drift": float(e["drift"][-1] / e["specific_energy"][0]),
        "max_abs_drift": float(np.max(np.abs(e["drift"]))),
        "front_start": float(f["front"][0]),
        "front_end": float(f["front"][-1]),
        "top_end": float(f["top"][-1]),
    }
