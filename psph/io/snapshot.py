"""HDF5 snapshots in the SWIFT layout (docs/architecture.md section 5).

One file per output.  ``/Header`` carries length-1 array attributes (a scalar
makes swiftsimio fail), ``/Units`` the cgs values of the scene's five code
units (:func:`psph.units.snapshot_units`: a binary scene's d, rho0 d^3, d / v0
and T0; 1 for a dimensionless scene, which ``/Header`` ``UnitSystem`` then
says), ``/PartType0`` the particle datasets, each with the five
unit-exponent attributes, its cgs conversion factor and the flag that it is
a physical (not comoving) value.  1D and 2D
runs still store 3-component ``Coordinates`` and ``Velocities``.  The resolved
scene (TOML text) and the psph version are stored in ``/Parameters`` so that a
snapshot says how it was made.
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field

import h5py
import numpy as np

from psph import __version__

# (U_M, U_L, U_t, U_I, U_T) exponents of each field.
_UNIT_EXPONENTS = {
    "Coordinates": (0, 1, 0, 0, 0),
    "Velocities": (0, 1, -1, 0, 0),
    "Masses": (1, 0, 0, 0, 0),
    "InternalEnergies": (0, 2, -2, 0, 0),
    "Densities": (1, -3, 0, 0, 0),
    "Pressures": (1, -1, -2, 0, 0),
    "SmoothingLengths": (0, 1, 0, 0, 0),
    "ParticleIDs": (0, 0, 0, 0, 0),
    "Accelerations": (0, 1, -2, 0, 0),
    "IsFixed": (0, 0, 0, 0, 0),
}
_UNIT_NAMES = ("U_M", "U_L", "U_t", "U_I", "U_T")

# particle-store field -> (dataset name, needs 3 components)
SNAPSHOT_FIELDS = {
    "position": ("Coordinates", True),
    "velocity": ("Velocities", True),
    "mass": ("Masses", False),
    "internal_energy": ("InternalEnergies", False),
    "density": ("Densities", False),
    "pressure": ("Pressures", False),
    "smoothing_length": ("SmoothingLengths", False),
    "ids": ("ParticleIDs", False),
    "fixed": ("IsFixed", False),
}


class SnapshotError(Exception):
    """A file that is not a readable psph/SWIFT snapshot."""


@dataclass
class Snapshot:
    """One snapshot read back into memory (the whole global particle set)."""

    path: str
    time: float
    step: int
    dimension: int
    box_size: np.ndarray
    fields: dict = field(default_factory=dict)
    scene_text: str = ""
    code: str = "psph"
    version: str = ""
    #: the unit system (``system`` and the five cgs units, :func:`read_units`); {} without /Units
    units: dict = field(default_factory=dict)
    #: the domain's lower corner (``/Header`` ``BoxLow``), None in files written without it
    box_low: np.ndarray | None = None

    @property
    def scene(self) -> dict:
        """The resolved scene the run used, as a nested dict."""
        if not self.scene_text:
            return {}
        try:
            return tomllib.loads(self.scene_text)
        except tomllib.TOMLDecodeError as exc:
            raise SnapshotError(f"{self.path!r}: its /Parameters scene_toml is not valid TOML "
                                f"({exc}): the file is damaged") from None

    def __getitem__(self, name):
        return self.fields[name]

    @property
    def n_particles(self) -> int:
        return len(self.fields["ids"])


def _pad3(a: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], 3), dtype=np.float64)
    out[:, : a.shape[1]] = a
    return out


def _reproducibility(scene_text: str) -> str:
    """The scene's [parallel] reproducibility ("bitwise" when unset)."""
    try:
        return str(tomllib.loads(scene_text).get("parallel", {}).get("reproducibility",
                                                                    "bitwise"))
    except tomllib.TOMLDecodeError:
        return "unknown"


def write_header(f: h5py.File, *, time, step, dimension, box_size, n_total, scene_text, units=None,
                 box_lo=None):
    """Write /Header, /Units, /Parameters and /Code of a snapshot.

    ``units`` (mass, length, time, current, temperature in cgs, and
    ``system``) defaults to the scene's, :func:`psph.units.snapshot_units`.
    ``box_lo`` is the domain's lower corner (``/Header`` ``BoxLow``; SWIFT's
    box starts at 0, psph's need not).
    """
    from psph.units import snapshot_units

    units = dict(units) if units is not None else snapshot_units(scene_text)
    hdr = f.create_group("Header")
    box = np.zeros(3)
    box[: len(box_size)] = box_size
    counts = np.zeros(7, dtype=np.uint64)
    counts[0] = n_total
    hdr.attrs["BoxSize"] = box
    if box_lo is not None:
        low = np.zeros(3)
        low[: len(box_lo)] = box_lo
        hdr.attrs["BoxLow"] = low
    hdr.attrs["NumPart_ThisFile"] = counts
    hdr.attrs["NumPart_Total"] = counts
    hdr.attrs["NumPart_Total_HighWord"] = np.zeros(7, dtype=np.uint64)
    hdr.attrs["NumFilesPerSnapshot"] = np.array([1], dtype=np.int32)
    hdr.attrs["MassTable"] = np.zeros(7)
    hdr.attrs["Time"] = np.array([time], dtype=np.float64)
    hdr.attrs["Step"] = np.array([step], dtype=np.int64)
    hdr.attrs["Dimension"] = np.array([dimension], dtype=np.int32)
    hdr.attrs["Redshift"] = np.array([0.0])
    hdr.attrs["Scale-factor"] = np.array([1.0])
    hdr.attrs["Code"] = "psph"
    write_units(f, units)
    par = f.create_group("Parameters")
    par.attrs["scene_toml"] = scene_text
    code = f.create_group("Code")
    code.attrs["Code"] = "psph"
    code.attrs["psph_version"] = __version__
    # bitwise: the same bits on any rank count; fast: each pair once, fastmath
    code.attrs["reproducibility"] = _reproducibility(scene_text)


#: the /Units attribute of each unit (SWIFT's names; swiftsimio reads exactly these five)
UNIT_LABELS = {"mass": "Unit mass in cgs (U_M)", "length": "Unit length in cgs (U_L)",
               "time": "Unit time in cgs (U_t)", "current": "Unit current in cgs (U_I)",
               "temperature": "Unit temperature in cgs (U_T)"}
_UNIT_CGS = ("g", "cm", "s", "A", "K")
_DESCRIPTIONS = {
    "Coordinates": "Positions (3 components; unused ones 0 in 1D and 2D)",
    "Velocities": "Velocities (3 components; unused ones 0 in 1D and 2D)",
    "Masses": "Masses", "InternalEnergies": "Specific internal energies u",
    "Densities": "SPH densities", "Pressures": "Pressures",
    "SmoothingLengths": "Smoothing lengths h (the kernel's support is a multiple of h: "
                        "/Parameters scene_toml [kernel])",
    "ParticleIDs": "Unique particle ids", "IsFixed": "1 for fixed (wall) particles",
    "Accelerations": "Accelerations"}


def write_units(f: h5py.File, units: dict) -> None:
    """Write ``/Units`` (the five cgs values) and ``/Header`` ``UnitSystem``.

    Only the five SWIFT attributes go into ``/Units``: swiftsimio reads every
    attribute there as a unit and fails on any other.  The system's name
    ("binary", "dimensionless") is ``/Header`` ``UnitSystem``.
    """
    u = f.require_group("Units")
    for name, label in UNIT_LABELS.items():
        u.attrs[label] = np.array([float(units.get(name, 1.0))])
    f.require_group("Header").attrs["UnitSystem"] = str(units.get("system", "given"))


def read_units(f: h5py.File) -> dict:
    """The unit system of an open snapshot or checkpoint ({} when it has no /Units)."""
    if "Units" not in f:
        return {}
    out = {name: float(np.ravel(f["Units"].attrs[label])[0])
           for name, label in UNIT_LABELS.items() if label in f["Units"].attrs}
    system = f["Header"].attrs.get("UnitSystem", "") if "Header" in f else ""
    out["system"] = (system.decode() if isinstance(system, bytes) else str(system)) or "cgs"
    return out


def create_datasets(f: h5py.File, n_total: int, dtypes: dict) -> dict:
    """Create the /PartType0 datasets (global size n_total); returns name -> dataset.

    Each dataset gets SWIFT's unit metadata from the file's /Units (written
    first by :func:`write_header`): the five exponents, the cgs conversion
    factor and its expression, and "Value stored as physical" = 1 with
    "Property can be converted to comoving" = 0, so that swiftsimio reads
    physical (not comoving) values in the scene's units.
    """
    units = read_units(f)
    dimensionless = units.get("system") == "dimensionless"
    grp = f.create_group("PartType0")
    out = {}
    for name, (dtype, ncomp) in dtypes.items():
        shape = (n_total, ncomp) if ncomp > 1 else (n_total,)
        ds = grp.create_dataset(name, shape=shape, dtype=dtype)
        exponents = _UNIT_EXPONENTS.get(name, (0,) * 5)
        for uname, e in zip(_UNIT_NAMES, exponents):
            ds.attrs[f"{uname} exponent"] = np.array([float(e)])
        ds.attrs["a-scale exponent"] = np.array([0.0])
        ds.attrs["h-scale exponent"] = np.array([0.0])
        factor = 1.0
        for unit, e in zip(("mass", "length", "time", "current", "temperature"), exponents):
            factor *= units.get(unit, 1.0) ** e
        ds.attrs["Conversion factor to CGS (not including cosmological corrections)"] = \
            np.array([factor])
        ds.attrs["Conversion factor to physical CGS (including cosmological corrections)"] = \
            np.array([factor])
        symbol = " ".join(f"{c}**{e:g}" if e != 1 else c
                          for c, e in zip(_UNIT_CGS, exponents) if e) or "dimensionless"
        ds.attrs["Expression for physical CGS units"] = (
            "dimensionless (code units: the scene has no physical scale)" if dimensionless
            else f"{factor:.9g} {symbol}")
        ds.attrs["Value stored as physical"] = np.array([1], dtype=np.int32)
        ds.attrs["Property can be converted to comoving"] = np.array([0], dtype=np.int32)
        ds.attrs["Description"] = _DESCRIPTIONS.get(name, name)
        out[name] = ds
    return out


def snapshot_arrays(store, fields=SNAPSHOT_FIELDS) -> dict:
    """The datasets of a snapshot built from a particle store's active rows."""
    out = {}
    for key, (name, vec) in fields.items():
        if not store.has(key):
            continue
        a = store.active(key)
        if key == "fixed":
            a = a.astype(np.uint8)
        out[name] = _pad3(a) if vec else np.ascontiguousarray(a)
    return out


def write_snapshot_serial(path, arrays: dict, **header) -> None:
    """Write a whole snapshot from one process (arrays hold all particles).

    The file is written under a temporary name and renamed, so a crash never
    leaves a half-written snapshot under the final name.
    """
    from psph.io.errors import hdf5_image, write_file_bytes

    tmp = f"{path}.tmp{os.getpid()}"
    n = len(arrays["ParticleIDs"])

    def build(f):
        write_header(f, n_total=n, **header)
        dsets = create_datasets(
            f, n, {k: (v.dtype, v.shape[1] if v.ndim > 1 else 1) for k, v in arrays.items()})
        for k, v in arrays.items():
            dsets[k][...] = v

    # made in memory, then written: a full disk is one WriteFailed, no temporary file
    write_file_bytes(tmp, hdf5_image(build), path)
    os.replace(tmp, path)


def read_snapshot(path) -> Snapshot:
    """Read a snapshot written by psph (or a SWIFT-layout gas snapshot).

    Raises
    ------
    SnapshotError
        If the file is missing, is not HDF5, or lacks the SWIFT layout.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SnapshotError(f"snapshot {path!r} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise SnapshotError(f"{path!r} is not a readable HDF5 file ({exc})") from None
    try:
        with f:
            snap = _read_open(f, path)
    except (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError) as exc:
        # h5py's errors for a file that opens but whose metadata or data is damaged, and
        # numpy's for attributes of the wrong type or shape (UnicodeDecodeError is a ValueError)
        raise SnapshotError(f"{path!r} is damaged: HDF5 cannot read it ({exc})") from None
    check_particles(path, snap.fields, snap.dimension)
    return snap


#: datasets that must be finite and > 0 (a psph snapshot never holds another value:
#: psph.guards stops a run before a non-finite state is written)
_POSITIVE = ("mass", "smoothing_length")
_NON_NEGATIVE = ("density",)


def check_particles(path, fields: dict, dim: int) -> None:
    """Refuse particle arrays that no run writes: a damaged file, or another code's layout.

    Floating-point data are finite, masses and smoothing lengths positive,
    densities non-negative, ids unique integers (the shapes are checked on
    reading).  Raises SnapshotError.
    """
    n = len(fields["ids"])
    for key, a in fields.items():
        name = SNAPSHOT_FIELDS.get(key, (key,))[0]
        with np.errstate(over="ignore", invalid="ignore"):  # the sum screens, overflow is fine
            screen = a.dtype.kind != "f" or not a.size or np.isfinite(np.sum(a))
        if not screen and not np.all(np.isfinite(a)):
            bad = int(np.argmax(~np.isfinite(a.reshape(n, -1)).any(axis=1)))
            raise SnapshotError(f"{path!r}: /PartType0/{name} holds a non-finite value (particle "
                                f"id {fields['ids'][bad]}): the file is damaged")
    for key, low, word in [(k, 0.0, "positive") for k in _POSITIVE] \
            + [(k, None, "non-negative") for k in _NON_NEGATIVE]:
        a = fields.get(key)
        if a is None or not a.size or a.dtype.kind not in "fiu":
            continue
        bad = (a <= low) if low is not None else (a < 0)
        if bad.any():
            i = int(np.argmax(bad))
            raise SnapshotError(f"{path!r}: /PartType0/{SNAPSHOT_FIELDS[key][0]} = {a[i]:.6g} for "
                                f"particle id {fields['ids'][i]} (must be {word}): the file is "
                                "damaged")
    ids = fields["ids"]  # sorted by read_snapshot
    if ids.dtype.kind not in "iu":
        raise SnapshotError(f"{path!r}: /PartType0/ParticleIDs are {ids.dtype}, not integers: "
                            "not a psph snapshot")
    if n > 1 and np.any(ids[1:] == ids[:-1]):
        dup = ids[1:][ids[1:] == ids[:-1]][0]
        raise SnapshotError(f"{path!r}: particle id {dup} appears twice in /PartType0/ParticleIDs:"
                            " the file is damaged")


def _read_open(f, path) -> Snapshot:
    if "Header" not in f or "PartType0" not in f:
        raise SnapshotError(
            f"{path!r} has no /Header or /PartType0 group: not a SWIFT-layout snapshot")
    hdr = f["Header"].attrs
    missing = [k for k in ("Time", "BoxSize") if k not in hdr]
    if missing:
        raise SnapshotError(f"{path!r}: /Header lacks the attribute {missing[0]!r}: "
                            "not a SWIFT-layout snapshot psph can read")
    dim = int(np.ravel(hdr.get("Dimension", [3]))[0])
    if dim not in (1, 2, 3):
        raise SnapshotError(f"{path!r}: /Header Dimension = {dim}: the file is damaged or not "
                            "a psph snapshot")
    pt = f["PartType0"]
    names = {v[0]: k for k, v in SNAPSHOT_FIELDS.items()}
    fields = {}
    for name, ds in pt.items():
        key = names.get(name, name)
        a = ds[...]
        if name in ("Coordinates", "Velocities") and (a.ndim != 2 or a.shape[1] < dim):
            raise SnapshotError(f"{path!r}: /PartType0/{name} has shape {a.shape}, not "
                                "(N, 3): not a SWIFT-layout snapshot psph can read")
        if name in ("Coordinates", "Velocities"):
            a = np.ascontiguousarray(a[:, :dim])
        if name == "IsFixed":
            a = a.astype(bool)
        fields[key] = a
    if "ids" not in fields:
        raise SnapshotError(f"{path!r} has no /PartType0/ParticleIDs")
    n = len(fields["ids"]) if fields["ids"].ndim else -1
    for key, a in fields.items():
        if a.ndim == 0 or a.shape[0] != n:
            raise SnapshotError(f"{path!r}: /PartType0/{SNAPSHOT_FIELDS.get(key, (key,))[0]} "
                                f"has shape {a.shape} for {n} particle ids: the file is "
                                "damaged or not a psph snapshot")
    order = np.argsort(fields["ids"], kind="stable")
    fields = {k: v[order] for k, v in fields.items()}
    scene_text = ""
    if "Parameters" in f and "scene_toml" in f["Parameters"].attrs:
        scene_text = f["Parameters"].attrs["scene_toml"]
        if isinstance(scene_text, bytes):
            scene_text = scene_text.decode()
    code = f["Code"].attrs.get("Code", "unknown") if "Code" in f else "unknown"
    version = f["Code"].attrs.get("psph_version", "") if "Code" in f else ""
    return Snapshot(
        path=path,
        time=float(np.ravel(hdr["Time"])[0]),
        step=int(np.ravel(hdr.get("Step", [0]))[0]),
        dimension=dim,
        box_size=np.asarray(hdr["BoxSize"], dtype=float)[:dim],
        fields=fields,
        scene_text=scene_text,
        code=str(code),
        version=str(version),
        units=read_units(f),
        box_low=(np.asarray(hdr["BoxLow"], dtype=float)[:dim] if "BoxLow" in hdr else None),
    )
