"""The paper's inviscid B4 ring per scheme, quick: which scheme's artificial viscosity
spreads a Keplerian ring (benchmarks/ring_schemes.py --quick, docs/paper.md "B4").

The quick preset (4 000 particles, pressure and physical viscosity off, alpha = 1,
beta = 2, to t = 0.593): nu_eff / (c_s h) = (tau_fit - tau0) / (12 c_s h t) from the
best-fitting tau of eq. B1.  Measured on the quick ring: sph 0.051, GASPHER with the
volume self term 0.032, asph -0.012, sph with the Morris-Monaghan switch 0.000; on the
40 000-particle ring 0.039, 0.032, -0.006, 0.002 -- the same order.  GASPHER with its
default Shepard density spreads the quick ring more than SPH: 0.067.  The runs are
deterministic (seeded positions), so the bounds only need to hold the headline: SPH
spreads more than GASPHER with the volume self term and less than with the Shepard
density, ASPH not beyond the counting noise, and the switch stops SPH's spreading.
"""
import os

import pytest

from psph.analysis.ring import ring_fit_tau
from psph.scene import load_scene

RING = os.path.join(os.path.dirname(__file__), "..", "jobs", "ring.toml")


def nu_eff(tmp_path, sets):
    from psph.io.snapshot import read_snapshot
    from psph.run import run_scene

    sc = load_scene(RING, "quick", ["physics.viscosity=none"] + sets)
    summary = run_scene(sc, str(tmp_path), progress=False)
    snap = read_snapshot(summary.snapshots[-1])
    cs_h = sc.eos.sound_speed * sc.kernel.h
    return (ring_fit_tau(snap) - sc.setup.tau0) / (12.0 * cs_h * snap.time)


@pytest.mark.slow
def test_sph_spreads_the_inviscid_ring_most_gasper_less_asph_not_and_the_switch_stops_it(
        tmp_path):
    nu = {name: nu_eff(tmp_path / name, sets) for name, sets in (
        ("sph", ["kernel.scheme=sph"]), ("gasper", ["kernel.scheme=gasper"]),
        ("gasper_volume", ["kernel.scheme=gasper", "kernel.self_term=volume"]),
        ("asph", ["kernel.scheme=asph"]),
        ("sph+mm", ["kernel.scheme=sph", "physics.av_switch=morris_monaghan"]))}
    # measured 0.051 / 0.067 / 0.032 / -0.012 / 0.000: the bounds sit halfway between
    # the gaps
    assert nu["sph"] > 0.04
    assert 0.02 < nu["gasper_volume"] < nu["sph"] - 0.01
    assert nu["gasper"] > nu["sph"] + 0.008
    assert abs(nu["asph"]) < 0.02
    assert abs(nu["sph+mm"]) < 0.005
