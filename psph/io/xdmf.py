"""XDMF descriptions of snapshots, for ParaView and VisIt (``psph xdmf``; docs/io.md).

An XDMF file is XML that says where the arrays are; the data stay in the
HDF5 snapshots.  Each snapshot is one ``Uniform`` grid of N points
(``Polyvertex`` topology) with ``/PartType0/Coordinates`` as its XYZ
geometry and every other ``/PartType0`` dataset as a node attribute (Scalar
for (N,), Vector for (N, 3)); a run directory gets one ``Temporal``
collection of all its snapshots, with each snapshot's time (code units), so
that ParaView opens the run as a time series.  HDF5 paths are relative to the
XDMF file, so a run directory can be moved or copied as a whole.
"""
from __future__ import annotations

import glob
import os
import re
import xml.etree.ElementTree as ET

import h5py
import numpy as np

from psph.io.snapshot import SnapshotError, read_units

#: numpy dtype kind -> XDMF NumberType
_NUMBER_TYPES = {"f": "Float", "i": "Int", "u": "UInt", "b": "UChar"}
_SNAPSHOT = re.compile(r"snapshot_(\d+)\.h5$")


def number_type(dtype) -> tuple[str, int]:
    """(XDMF NumberType, Precision in bytes) of a numpy dtype."""
    dtype = np.dtype(dtype)
    kind = "UChar" if dtype.kind == "u" and dtype.itemsize == 1 else _NUMBER_TYPES.get(dtype.kind)
    if kind is None:
        raise SnapshotError(f"dtype {dtype} has no XDMF number type")
    return kind, dtype.itemsize


def _data_item(parent, h5_name, ds) -> None:
    kind, precision = number_type(ds.dtype)
    item = ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, ds.shape)),
                         NumberType=kind, Precision=str(precision), Format="HDF")
    item.text = f"{h5_name}:{ds.name}"


def _grid(parent, path, xdmf_dir) -> None:
    """One snapshot as a Uniform grid of points under ``parent``."""
    name = os.path.relpath(os.path.abspath(path), xdmf_dir)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise SnapshotError(f"{path!r} is not a readable HDF5 file ({exc})") from None
    with f:
        if "PartType0" not in f or "Coordinates" not in f["PartType0"] or "Header" not in f:
            raise SnapshotError(f"{path!r} has no /Header or /PartType0/Coordinates: "
                                "not a psph snapshot")
        pt = f["PartType0"]
        coords = pt["Coordinates"]
        n = coords.shape[0]
        grid = ET.SubElement(parent, "Grid", Name=os.path.splitext(os.path.basename(path))[0],
                             GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(np.ravel(f["Header"].attrs["Time"])[0])))
        units = read_units(f)
        if units:
            ET.SubElement(grid, "Information", Name="UnitSystem", Value=units["system"])
            ET.SubElement(grid, "Information", Name="TimeUnit_s", Value=repr(units["time"]))
        ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                      NodesPerElement="1")
        geometry = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
        _data_item(geometry, name, coords)
        for key in sorted(pt):
            ds = pt[key]
            if key == "Coordinates" or ds.shape[0] != n or ds.ndim > 2:
                continue
            if ds.ndim == 2 and ds.shape[1] != 3:
                continue  # XDMF attributes are Scalar or 3-component Vector
            attr = ET.SubElement(grid, "Attribute", Name=key, Center="Node",
                                 AttributeType="Scalar" if ds.ndim == 1 else "Vector")
            _data_item(attr, name, ds)


def _write(root, out_path) -> str:
    tree = ET.ElementTree(root)
    ET.indent(tree)
    tmp = f"{out_path}.tmp{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(b'<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n')
        tree.write(fh, encoding="utf-8", xml_declaration=False)
        fh.write(b"\n")
    os.replace(tmp, out_path)
    return out_path


def write_xdmf(target, out_path=None) -> str:
    """Write the XDMF of a run directory (all its snapshots, a time series) or one snapshot.

    A run directory gets ``RUN_DIR/snapshots.xdmf``, a snapshot
    ``snapshot_NNNN.xdmf`` beside it (or ``out_path``).  Returns the path.

    Raises
    ------
    SnapshotError
        A missing path, a directory without ``snapshot_NNNN.h5``, or a file
        that is not a psph snapshot.
    """
    target = os.fspath(target)
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    if os.path.isdir(target):
        snaps = sorted(p for p in glob.glob(os.path.join(target, "snapshot_*.h5"))
                       if _SNAPSHOT.search(p))
        if not snaps:
            raise SnapshotError(f"{target!r} holds no snapshot_NNNN.h5: give the --out "
                                "directory of a psph run, or a snapshot file")
        out_path = out_path or os.path.join(target, "snapshots.xdmf")
        series = ET.SubElement(domain, "Grid", Name=os.path.basename(os.path.abspath(target)),
                               GridType="Collection", CollectionType="Temporal")
        for p in snaps:
            _grid(series, p, os.path.dirname(os.path.abspath(out_path)))
    elif os.path.isfile(target):
        out_path = out_path or os.path.splitext(target)[0] + ".xdmf"
        _grid(domain, target, os.path.dirname(os.path.abspath(out_path)))
    else:
        raise SnapshotError(f"{target!r} does not exist: give a run directory or a snapshot")
    return _write(root, out_path)
