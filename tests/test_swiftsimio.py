"""swiftsimio, a real reader, opens psph snapshots in 1D, 2D and 3D.

Given a short run in each dimension, when its last snapshot is loaded with
swiftsimio, then the coordinates, masses and densities equal what psph wrote
(bit for bit) and the header carries the time, the scene and the psph version.
"""
import os

import numpy as np
import pytest

from psph import __version__
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import load_scene

sw = pytest.importorskip("swiftsimio")

LATTICE = """
[scene]
name = "lattice{dim}d"
dimension = {dim}
end_time = 10.0
[kernel]
type = "cubic"
h = {h}
[boundaries]
periodic = {axes}
[setup]
kind = "lattice"
n_per_axis = {k}
jitter = 0.2
velocity = [0.1, 0.2, 0.3]
"""
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scene_for(dim, tmp_path):
    if dim == 1:
        return load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick")
    k = {2: 10, 3: 6}[dim]
    text = LATTICE.format(dim=dim, k=k, h=1.3 / k, axes=repr(["x", "y", "z"][:dim]))
    p = tmp_path / f"lattice{dim}.toml"
    p.write_text(text)
    return load_scene(p)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_swiftsimio_reads_what_psph_wrote(dim, tmp_path):
    sc = scene_for(dim, tmp_path)
    summary = run_scene(sc, str(tmp_path / "run"), steps=3, progress=False)
    path = summary.snapshots[-1]
    ours = read_snapshot(path)
    data = sw.load(path)
    order = np.argsort(np.asarray(data.gas.particle_ids), kind="stable")
    coords = np.asarray(data.gas.coordinates)[order]
    assert coords.shape == (ours.n_particles, 3)
    assert np.array_equal(coords[:, :dim], ours["position"])
    assert not coords[:, dim:].any()
    assert np.array_equal(np.asarray(data.gas.masses)[order], ours["mass"])
    assert np.array_equal(np.asarray(data.gas.densities)[order], ours["density"])
    assert np.array_equal(np.asarray(data.gas.velocities)[order][:, :dim], ours["velocity"])
    assert float(data.metadata.time) == ours.time == summary.time
    assert int(data.metadata.dimension) == dim
    assert ours.version == __version__
    assert ours.scene["scene"]["name"] == sc.name
    assert ours.scene["setup"] == sc.to_dict()["setup"]
