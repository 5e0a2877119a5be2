"""``psph info FILE``: a short summary of a snapshot."""
from __future__ import annotations

import numpy as np

from psph.io.snapshot import read_snapshot


def snapshot_info(path) -> str:
    snap = read_snapshot(path)
    lines = [f"{path}: {snap.code} {snap.version} snapshot, {snap.dimension}D",
             f"  time {snap.time:.6g}, step {snap.step}, {snap.n_particles} particles, "
             f"box {np.array2string(snap.box_size, precision=4)}"]
    for k, v in snap.fields.items():
        lines.append(f"  {k:18s} {str(v.dtype):8s} {str(v.shape):14s} "
                     f"min {np.min(v):.4g} max {np.max(v):.4g}" if v.size else f"  {k} (empty)")
    sc = snap.scene
    if sc:
        s = sc.get("scene", {})
        k = sc.get("kernel", {})
        lines.append(f"  scene {s.get('name')!r}: kernel {k.get('type')} h = {k.get('h')}, "
                     f"setup {sc.get('setup', {}).get('kind')}, end time {s.get('end_time')}")
    return "\n".join(lines)
