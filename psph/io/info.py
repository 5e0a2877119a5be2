"""``psph info FILE``: a short summary of a snapshot or a checkpoint."""
from __future__ import annotations

import h5py
import numpy as np

from psph.io.snapshot import read_snapshot, read_units
from psph.units import describe_snapshot_units


def snapshot_info(path, problems: list | None = None) -> str:
    """Time, particle count, fields with their ranges, the scene (snapshot or checkpoint).

    A checkpoint that fails verification is still summarised (its status line
    says why); the CheckpointError is appended to ``problems`` when given.
    """
    if _is_checkpoint(path):
        return checkpoint_info(path, problems)
    snap = read_snapshot(path)
    lines = [f"{path}: {snap.code} {snap.version} snapshot, {snap.dimension}D",
             f"  time {snap.time:.6g}{_seconds(snap.time, snap.units)}, step {snap.step}, "
             f"{snap.n_particles} particles, "
             f"box {np.array2string(snap.box_size, precision=4)}"]
    if snap.units:
        lines.append("  " + describe_snapshot_units(snap.units))
    lines += _field_lines(snap.fields)
    lines += _scene_lines(snap.scene)
    return "\n".join(lines)


def checkpoint_info(path, problems: list | None = None) -> str:
    from psph.io.checkpoint import CheckpointError, read_checkpoint, verify_checkpoint

    try:
        verify_checkpoint(path)
        status = "valid (SHA-256 matches)"
    except CheckpointError as exc:
        status = f"NOT VALID: {exc}"
        if problems is not None:
            problems.append(exc)
    try:
        ck = read_checkpoint(path, verify=False)
    except CheckpointError:
        if problems:
            raise problems[0] from None  # the first reason: the checksum, say
        raise
    lines = [f"{path}: psph {ck.version} checkpoint, {status}",
             f"  time {ck.time:.17g}, step {ck.step}, dt {ck.dt:.17g}, {ck.n_total} particles, "
             f"written on {ck.nranks} rank(s), end time {ck.end_time:g}",
             "  handlers: " + "; ".join(f"{k} {v}" for k, v in ck.handlers.items())]
    with h5py.File(path, "r") as f:
        units = read_units(f)
    if units:
        lines.append("  " + describe_snapshot_units(units))
    if ck.counters:
        lines.append("  counters: " + ", ".join(f"{k} = {v}" for k, v in ck.counters.items()))
    lines += _field_lines(ck.arrays)
    from psph.guards import CHECKED_FIELDS

    bad = [k for k in CHECKED_FIELDS if k in ck.arrays and not np.all(np.isfinite(ck.arrays[k]))]
    if bad and problems is not None and not problems:
        # psph never checkpoints a non-finite state (docs/stability.md): the file is damaged
        problems.append(CheckpointError(f"checkpoint {path!r}: /Particles/{bad[0]} holds a "
                                        "non-finite value: the file is damaged; use an older "
                                        "checkpoint"))
    import tomllib
    try:
        lines += _scene_lines(tomllib.loads(ck.scene_text))
    except tomllib.TOMLDecodeError as exc:
        raise CheckpointError(f"checkpoint {path!r}: its scene_toml is not valid TOML ({exc}): "
                              "the file is damaged") from None
    return "\n".join(lines)


def _seconds(t, units) -> str:
    """' (T s)' for a snapshot with physical units, else ''."""
    if not units or units.get("system") == "dimensionless":
        return ""
    return f" ({t * units['time']:.6g} s)"


def _is_checkpoint(path) -> bool:
    try:
        with h5py.File(path, "r") as f:
            return "State" in f and "Particles" in f
    except (OSError, RuntimeError):  # not HDF5, or damaged: read_snapshot says which
        return False


def _field_lines(fields) -> list:
    out = []
    for k, v in fields.items():
        if v.size:
            out.append(f"  {k:18s} {str(v.dtype):8s} {str(v.shape):14s} "
                       f"min {np.min(v):.4g} max {np.max(v):.4g}")
        else:
            out.append(f"  {k} (empty)")
    return out


def _scene_lines(sc) -> list:
    if not sc:
        return []
    s = sc.get("scene", {})
    k = sc.get("kernel", {})
    return [f"  scene {s.get('name')!r}: {s.get('dimension')}D, kernel {k.get('type')} "
            f"h = {k.get('h')}, setup {sc.get('setup', {}).get('kind')}, "
            f"end time {s.get('end_time')}"]
