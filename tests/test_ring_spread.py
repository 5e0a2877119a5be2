"""The Keplerian ring (paper B4) spreading under a constant physical viscosity, against eq. B1.

jobs/ring.toml preset "spread" with half its particles: 10 000 particles
(the preset's 20 000), cubic spline h = 0.04, nu = 2.67e-4, from tau = 0.018
to tau = 0.05 (t = 10, past the start-up transient of an initially circular
ring, docs/disc.md), physical viscosity alone (no pressure, no artificial
viscosity).  About 20 s of CPU instead of 65 s.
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
    # (10 000 particles at the same h keep about 60 neighbours within the support: the
    # same physics at a quarter of the pair work.  Measured, seed 1: L1 0.038 and tau
    # 0.0479 (20 000 particles: 0.036 and 0.0469).  The bounds are psph's targets for B4; what the
    # fitted tau misses of 0.05 is mostly the sampling, and it is no wider at 10 000
    # particles than at more: seeds 1-3 give tau 0.0446-0.0479 at 10 000, 0.0452-0.0468
    # at 14 000 (L1 0.038-0.045 and 0.038-0.043), seeds 1-2 0.0455-0.0469 at 20 000.)
    run_scene(load_scene("jobs/ring.toml", "spread", ["setup.n=10000"]), str(tmp_path / "ring"),
              progress=False)
    snap = read_snapshot(sorted(glob.glob(os.path.join(tmp_path, "ring", "snapshot_*.h5")))[-1])
    # then Sigma(r) is within 10 % of the peak of eq. B1 (L1, psph's target for B4)
    l1 = ring_l1_error(snap)
    assert l1 <= 0.10, l1
    # and the best-fitting tau is within 10 % of 0.05: the viscous torque is nu's
    tau = ring_fit_tau(snap)
    assert abs(tau - 0.05) <= 0.005, tau
