"""Shared by the extremes tests: a small periodic 2D lattice that checkpoints every 4 steps."""
import pytest

LATTICE = """
[scene]
name = "lattice2d"
dimension = 2
end_time = 1000.0
statistics_every = 5
snapshot_interval = 0.05
[kernel]
type = "cubic"
h = 0.08
[boundaries]
periodic = ["x", "y"]
[checkpoint]
every_steps = 4
[setup]
kind = "lattice"
n_per_axis = 12
jitter = 0.3
velocity = [0.3, -0.2, 0.0]
"""


@pytest.fixture
def scene_file(tmp_path):
    p = tmp_path / "lattice.toml"
    p.write_text(LATTICE)
    return str(p)
