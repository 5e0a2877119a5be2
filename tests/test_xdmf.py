"""``psph xdmf`` describes a run's snapshots for ParaView / VisIt, pointing at datasets that exist.

Given a 3-step run of a jittered 3D lattice (two snapshots: t = 0 and the
end), when ``psph xdmf RUN_DIR`` writes ``snapshots.xdmf``, then the XML
parses, holds one Temporal collection with a grid per snapshot at the
snapshot's time, and every DataItem names an HDF5 file (relative to the
XDMF) and dataset that exist with the Dimensions, NumberType and Precision
it states; every /PartType0 dataset is there, Coordinates as the geometry.
A single snapshot gets its own .xdmf; a directory without snapshots is a
one-line error.
"""
import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np

from psph.cli import main
from psph.io.snapshot import read_snapshot
from psph.io.xdmf import number_type
from psph.run import run_scene
from psph.scene import load_scene

SCENE = """
[scene]
name = "lattice3d"
dimension = 3
end_time = 10.0
[kernel]
type = "cubic"
h = 0.26
[boundaries]
periodic = ["x", "y", "z"]
[setup]
kind = "lattice"
n_per_axis = 5
jitter = 0.2
velocity = [0.1, 0.2, 0.3]
"""


def check_data_items(xdmf_path, grid):
    """Every DataItem under ``grid`` names an existing dataset of the stated shape and type."""
    base = os.path.dirname(xdmf_path)
    names = []
    for item in grid.iter("DataItem"):
        assert item.get("Format") == "HDF"
        fname, dset = item.text.strip().split(":", 1)
        assert not os.path.isabs(fname)
        with h5py.File(os.path.join(base, fname), "r") as f:
            assert dset in f, dset
            ds = f[dset]
            assert tuple(int(d) for d in item.get("Dimensions").split()) == ds.shape, dset
            assert (item.get("NumberType"), int(item.get("Precision"))) == number_type(ds.dtype)
        names.append((fname, dset))
    return names


def test_xdmf_of_a_run_names_every_dataset(tmp_path, capsys):
    scene_file = tmp_path / "lattice.toml"
    scene_file.write_text(SCENE)
    run_dir = tmp_path / "run"
    summary = run_scene(load_scene(scene_file), str(run_dir), steps=3, progress=False)
    assert len(summary.snapshots) == 2
    assert main(["xdmf", str(run_dir)]) == 0
    xdmf = str(run_dir / "snapshots.xdmf")
    assert capsys.readouterr().out.strip() == xdmf

    root = ET.parse(xdmf).getroot()
    assert root.tag == "Xdmf"
    series = root.find("Domain/Grid")
    assert series.get("GridType") == "Collection" and series.get("CollectionType") == "Temporal"
    grids = series.findall("Grid")
    assert [g.get("Name") for g in grids] == ["snapshot_0000", "snapshot_0001"]
    for grid, path in zip(grids, summary.snapshots):
        snap = read_snapshot(path)
        assert float(grid.find("Time").get("Value")) == snap.time
        topo = grid.find("Topology")
        assert topo.get("TopologyType") == "Polyvertex"
        assert int(topo.get("NumberOfElements")) == snap.n_particles == 125
        geometry = grid.find("Geometry")
        assert geometry.get("GeometryType") == "XYZ"
        assert geometry.find("DataItem").text.endswith(":/PartType0/Coordinates")
        named = check_data_items(xdmf, grid)
        assert {f for f, _ in named} == {os.path.basename(path)}
        with h5py.File(path, "r") as f:
            assert {d for _, d in named} == {f"/PartType0/{k}" for k in f["PartType0"]}
        kinds = {a.get("Name"): a.get("AttributeType") for a in grid.findall("Attribute")}
        assert kinds["Velocities"] == "Vector" and kinds["Densities"] == "Scalar"
        info = {i.get("Name"): i.get("Value") for i in grid.findall("Information")}
        assert info["UnitSystem"] == "dimensionless"
    assert float(grids[1].find("Time").get("Value")) > 0

    # one snapshot: its own file beside it, the same grid
    assert main(["xdmf", summary.snapshots[-1]]) == 0
    single = str(run_dir / "snapshot_0001.xdmf")
    assert capsys.readouterr().out.strip() == single
    grid = ET.parse(single).getroot().find("Domain/Grid")
    assert grid.get("Name") == "snapshot_0001" and len(check_data_items(single, grid)) == 9
    assert np.isclose(float(grid.find("Time").get("Value")), summary.time, rtol=0, atol=0)


def test_xdmf_of_a_directory_without_snapshots_is_an_error(tmp_path, capsys):
    assert main(["xdmf", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("psph: error: ") and "holds no snapshot_NNNN.h5" in err
