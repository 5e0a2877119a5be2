"""The spreading ring (paper B4, eq. B1) with the central viscosity form, and its ranks.

jobs/ring.toml preset "spread" (constant nu = 2.67e-4, tau 0.018 -> 0.05 over t = 10,
physical viscosity alone, h = 0.04) with 5000 particles, a quarter of the preset's:
about 30 neighbours within the cubic's support, 9-16 s of CPU per kernel.  The spread
ratio is (tau_fit - tau0) / (tau_set - tau0): the best-fitting viscous time against
the set one.  The Gaussian and GASPHER run with cutoff 3 (the scene's 4 costs 16/9 the
pairs and changes the kernel by exp(-9)).
"""
import glob
import os

import numpy as np
import pytest

from mpirun_cli import MPIRUN, psph_phases
from psph.analysis.ring import ring_fit_tau, ring_l1_error
from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics
from psph.run import run_scene
from psph.scene import load_scene

TAU0, TAU_END = 0.018, 0.05
KERNELS = {"cubic": ["kernel.scheme=sph"],
           "gaussian": ["kernel.scheme=none", "kernel.type=gaussian", "kernel.cutoff=3.0"],
           "gasper": ["kernel.scheme=gasper", "kernel.cutoff=3.0"]}


def spread_ring(tmp_path, form, sets):
    out = str(tmp_path / "ring")
    run_scene(load_scene("jobs/ring.toml", "spread", ["setup.n=5000",
                                                      f"physics.viscosity_form={form}", *sets]),
              out, progress=False)
    snap = read_snapshot(sorted(glob.glob(os.path.join(out, "snapshot_*.h5")))[-1])
    return snap, read_statistics(os.path.join(out, "statistics.csv"))


@pytest.mark.parametrize("kernel", list(KERNELS))
def test_ring_spreads_at_the_set_viscosity_with_the_central_form(tmp_path, kernel):
    # given the spreading ring with the central form, run to tau = 0.05
    snap, stats = spread_ring(tmp_path, "central", KERNELS[kernel])
    assert snap.time == pytest.approx(10.0)
    # then the best-fitting tau puts the spreading at 1.00 +- 0.05 of nu (measured, seed 1:
    # cubic 0.986, Gaussian 0.965, GASPHER 0.983; cubic seeds 2, 3: 0.966, 0.968)
    ratio = (ring_fit_tau(snap) - TAU0) / (TAU_END - TAU0)
    assert abs(ratio - 1.0) <= 0.05, ratio
    # and Sigma(r) is within 4 % of eq. B1's peak (L1; measured 0.028-0.030)
    l1 = ring_l1_error(snap)
    assert l1 <= 0.04, l1
    # and the ring's angular momentum is conserved to round-off (measured |dL/L| 4e-16 to
    # 2e-15 over 330 steps): the pair forces lie along x_ij and gravity is central
    lz = stats["lz"]
    assert abs(lz[-1] - lz[0]) <= 1e-13 * abs(lz[0])


def test_direct_form_spreads_the_ring_at_half_the_set_viscosity(tmp_path):
    # given the same ring (cubic) with the direct form
    snap, stats = spread_ring(tmp_path, "direct", KERNELS["cubic"])
    # then it spreads at about 0.46 of nu (the grad(eta) . sigma torque it misses) and
    # loses angular momentum (its c_s v_ji pair force is not along x_ij): measured
    # 0.456 and dL/L = -9.5e-4
    ratio = (ring_fit_tau(snap) - TAU0) / (TAU_END - TAU0)
    assert 0.35 < ratio < 0.6, ratio
    lz = stats["lz"]
    assert abs(lz[-1] - lz[0]) > 1e-5 * abs(lz[0])


STATE = ("position", "velocity", "density", "internal_energy", "mass")


def last_state(out):
    snaps = sorted(f for f in os.listdir(out) if f.startswith("snapshot_"))
    snap = read_snapshot(os.path.join(out, snaps[-1]))
    order = np.argsort(snap["ids"])
    return snap, {k: snap[k][order] for k in STATE + ("ids",)}


@pytest.mark.skipif(MPIRUN is None, reason="no mpirun")
@pytest.mark.parametrize("scene, steps, extra", [
    ("disc_viscous", 60, []),
    ("ring", 40, ["--set", "setup.n=2000", "--set", "kernel.scheme=sph"])])
def test_central_form_bitwise_on_1_2_3_ranks(tmp_path, scene, steps, extra):
    # given a quick scene with the central form (the viscous disc: GASPHER, Shakura-Sunyaev
    # nu, injection, accretion; the spreading ring: constant nu, free edges), run on 1, 2
    # and 3 ranks (the sampling moment and nu reach the other ranks as ghost fields)
    preset = "quick" if scene == "disc_viscous" else "spread"
    base = ["run", f"jobs/{scene}.toml", "--preset", preset, "--steps", str(steps),
            "--overwrite", "--set", "physics.viscosity_form=central", *extra]
    psph_phases([[(1, base + ["--out", tmp_path / "p1"])],
                 [(2, base + ["--out", tmp_path / "p2"])],
                 [(3, base + ["--out", tmp_path / "p3"])]])
    ref, fr = last_state(tmp_path / "p1")
    assert ref.step == steps
    # then every rank count gives the same bits
    for p in (2, 3):
        snap, f = last_state(tmp_path / f"p{p}")
        assert snap.step == ref.step and snap.time == ref.time
        assert np.array_equal(f["ids"], fr["ids"])
        for k in STATE:
            assert np.array_equal(f[k], fr[k]), (p, k)
