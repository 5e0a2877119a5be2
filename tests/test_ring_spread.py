"""The Keplerian ring (paper B4) spreading under a constant physical viscosity, against eq. B1.

jobs/ring.toml preset "spread": 20 000 particles, cubic spline h = 0.04,
nu = 2.67e-4, from tau = 0.018 to tau = 0.05 (t = 10, past the start-up
transient of an initially circular ring, docs/disc.md), physical viscosity
alone (no pressure, no artificial viscosity).
"""
import glob
import os

import pytest

from psph.analysis.ring import ring_fit_tau, ring_l1_error
from psph.io.snapshot import read_snapshot
from psph.run import run_scene
from psph.scene import load_scene


@pytest.mark.slow
def test_ring_spreads_as_lynden_bell_pringle(tmp_path):
    # given the spreading ring, when run to tau = 0.05 with the Flebbe stress
    run_scene(load_scene("jobs/ring.toml", "spread"), str(tmp_path / "ring"), progress=False)
    snap = read_snapshot(sorted(glob.glob(os.path.join(tmp_path, "ring", "snapshot_*.h5")))[-1])
    # then Sigma(r) is within 10 % of the peak of eq. B1 (L1, the figure)
    l1 = ring_l1_error(snap)
    assert l1 <= 0.10, l1
    # and the best-fitting tau is within 10 % of 0.05: the viscous torque is nu's
    tau = ring_fit_tau(snap)
    assert abs(tau - 0.05) <= 0.005, tau
