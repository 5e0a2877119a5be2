"""`psph run` on 2, 3 and 4 (oversubscribed) ranks: bitwise equal to 1 rank.

The quick tube: one `mpirun -n 4 --oversubscribe` job per test, which runs the
four command lines on sub-communicators of 1, 2, 3 and 4 ranks
(tests/mpirun_cli.py); the acceptance size: `psph run` under `mpirun -n P` for
each P (skipped where there is no mpirun):
jobs/sod_3d.toml, 50 steps, GASPHER and cubic spline, 1/2/3/4 ranks.  The
default suite runs the tube's ``quick`` preset (4 200 particles, the same
layout, walls and decomposition over 1-4 ranks, about a fifth of the time); the
issue-3 acceptance run itself (21 000 particles, about 90 s on an idle 2-core
machine) runs with PSPH_ACCEPTANCE=1:

    PSPH_ACCEPTANCE=1 python -m pytest tests/test_parallel_ranks.py
"""
import os

import numpy as np
import pytest

from mpirun_cli import MPIRUN, ROOT, psph, psph_phases
from psph.io.snapshot import read_snapshot

SCENE = os.path.join(ROOT, "jobs", "sod_3d.toml")
STATE = ("position", "velocity", "density", "internal_energy")
pytestmark = pytest.mark.skipif(MPIRUN is None, reason="no mpirun")


def last_snapshot(out):
    snaps = sorted(f for f in os.listdir(out) if f.startswith("snapshot_"))
    return read_snapshot(os.path.join(out, snaps[-1]))


def assert_bitwise_equal(ref, other):
    assert np.array_equal(ref["ids"], other["ids"])
    assert ref.time == other.time and ref.step == other.step
    for name in STATE:
        assert np.array_equal(ref[name], other[name]), name


#: (preset, particles): the quick tube in every run of the suite, the acceptance size on demand
SIZES = [("quick", 4_200),
         pytest.param("full", 21_000, marks=pytest.mark.skipif(
             os.environ.get("PSPH_ACCEPTANCE") != "1",
             reason="the 21 000-particle acceptance run: set PSPH_ACCEPTANCE=1 (about 90 s)"))]


@pytest.mark.slow
@pytest.mark.parametrize("preset, particles", SIZES)
@pytest.mark.parametrize("kernel", ["gasper", "cubic"])
def test_acceptance_sod_3d_50_steps_on_1_2_3_4_ranks(tmp_path, kernel, preset, particles):
    # given jobs/sod_3d.toml (its quick preset or the full 21 000 particles), 50 steps
    args = ["--steps", "50", "--set", f"kernel.type={kernel}"]
    if preset != "full":
        args += ["--preset", preset]
    run = {p: (p, ["run", SCENE, "--out", tmp_path / f"p{p}", "--overwrite", *args])
           for p in (1, 2, 3, 4)}
    # when run on 1, 2, 3 and 4 (oversubscribed) ranks: one mpirun -n 4 job, one run
    # after the other; the acceptance run as psph's target states it, `psph run` under
    # `mpirun -n P` for each P
    if preset == "full":
        for p, cmd in run.values():
            psph(p, cmd)
    else:
        psph_phases([[run[p]] for p in (1, 2, 3, 4)], timeout=1800)
    ref = last_snapshot(tmp_path / "p1")
    assert ref.n_particles == particles and ref.step == 50
    for p in (2, 3, 4):
        # then every particle's state, matched by id, is bitwise the same
        assert_bitwise_equal(ref, last_snapshot(tmp_path / f"p{p}"))
