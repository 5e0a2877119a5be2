"""Output handlers with a cadence: the step loop asks each one "are you due?"."""
from __future__ import annotations

import os

import numpy as np

from psph.io.snapshot import snapshot_arrays, write_snapshot_serial
from psph.physics.eos import pressure_and_sound_speed


class SnapshotWriter:
    """Writes ``snapshot_NNNN.h5`` at t = 0, every ``interval`` of simulated time, and at the end.

    Parameters
    ----------
    out_dir : str
    interval : float
        Simulated time between snapshots; 0 writes only the first and last.
    """

    def __init__(self, out_dir: str, interval: float, start_time: float = 0.0, index: int = 0):
        self.out_dir = out_dir
        self.interval = float(interval)
        self.index = index
        self.paths = []
        self.next_time = self._after(start_time) if index else start_time

    def state(self) -> dict:
        """What a checkpoint keeps: the next file's index and the next output time."""
        return {"index": self.index, "next_time": self.next_time, "interval": self.interval}

    def restore(self, d: dict) -> None:
        self.index = int(d["index"])
        self.next_time = float(d["next_time"])

    def _after(self, t):
        if self.interval <= 0:
            return float("inf")
        k = np.floor(t / self.interval + 1e-9) + 1
        return float(k * self.interval)

    def time_limit(self):
        """The next output time (the step loop lands on it exactly)."""
        return self.next_time

    def due(self, sim) -> bool:
        return sim.time >= self.next_time * (1 - 1e-12)

    def write(self, sim) -> str:
        path = os.path.join(self.out_dir, f"snapshot_{self.index:04d}.h5")
        write_snapshot(sim, path)
        self.paths.append(path)
        self.index += 1
        self.next_time = self._after(sim.time)
        return path


def write_snapshot(sim, path) -> None:
    """Write the simulation's current state as a SWIFT-layout snapshot."""
    s = sim.store
    ph = sim.physics
    # pressure from the final (not the predicted) internal energy of this step
    pressure_and_sound_speed(ph.eos, ph.gamma, ph.sound_speed, s["density"],
                             s["internal_energy"], s["pressure"], s["sound_speed"])
    header = dict(time=sim.time, step=sim.step_count, dimension=sim.dim,
                  box_size=np.asarray(sim.box_hi - sim.box_lo)[: sim.dim],
                  box_lo=np.asarray(sim.box_lo)[: sim.dim], scene_text=sim.scene.to_toml())
    writer = getattr(sim.domain, "write_snapshot", None)
    if writer is not None:
        writer(path, s, header)
    else:
        write_snapshot_serial(path, snapshot_arrays(s), **header)
