"""Adaptive h (scheme asph and asph_gradh) bitwise on 1, 2 and 3 ranks.

50 steps of the quick 3D Sod tube shortened to 30 layers (jobs/sod_3d.toml
--preset quick, 3 000 particles, periodic cross-section): every particle's h is solved per
particle from the previous step's h, over neighbours in the grid's order, and
the ghost margin follows the global largest support, so the state after 50
steps (h included) is the same to the last bit on any rank count.  A run
stopped half way on 3 ranks and resumed on 2 continues bit for bit (asph).
"""
import os

import numpy as np
import pytest

from mpirun_cli import MPIRUN, psph_phases
from psph.io.snapshot import read_snapshot

STATE = ("position", "velocity", "density", "internal_energy", "smoothing_length")
pytestmark = pytest.mark.skipif(MPIRUN is None, reason="no mpirun")


def last_state(out):
    snaps = sorted(f for f in os.listdir(out) if f.startswith("snapshot_"))
    snap = read_snapshot(os.path.join(out, snaps[-1]))
    order = np.argsort(snap["ids"])
    return snap.step, snap.time, {k: snap[k][order] for k in STATE + ("ids",)}


def assert_same(a, b):
    assert a[:2] == b[:2]
    for k in STATE + ("ids",):
        assert np.array_equal(a[2][k], b[2][k]), k


#: the quick tube shortened to 30 lattice layers (3 000 particles, 4 wall layers each end)
SHORT = ["--set", "setup.n_x=30", "--set", "setup.x_max=0.2857142857142857",
         "--set", "setup.x_interface=0.14285714285714285"]


@pytest.mark.slow
@pytest.mark.parametrize("scheme, resume, guess", [
    ("asph", True, []),
    # a starting guess h = 0.5 dx: the first solve outgrows the search (its reach is
    # 1.25 * 2 * 0.5 dx, h needs 1.2 dx) and the ghost exchange is redone, twice widened
    ("asph_gradh", False, ["--set", "kernel.h=0.0047619047619047615"])])
def test_adaptive_h_sod_3d_50_steps_bitwise_on_1_2_3_ranks_and_resumed(tmp_path, scheme,
                                                                       resume, guess):
    base = ["run", "jobs/sod_3d.toml", "--preset", "quick", "--overwrite",
            "--set", f"kernel.scheme={scheme}", *SHORT, *guess]
    # one mpirun -n 3 job: on 1, 2 and 3 ranks, then (asph) stopped half way on 3 ranks
    # and resumed on 2
    phases = [[(1, base + ["--steps", "50", "--out", tmp_path / "p1"])],
              [(2, base + ["--steps", "50", "--out", tmp_path / "p2"])],
              [(3, base + ["--steps", "50", "--out", tmp_path / "p3"])]]
    half = tmp_path / "half"
    if resume:
        phases += [[(3, base + ["--steps", "25", "--out", half])],
                   [(2, ["resume", half, "--steps", "50"])]]
    psph_phases(phases)
    ref = last_state(tmp_path / "p1")
    assert ref[0] == 50
    # h adapted (both states start at h = eta dx; the waves and the walls' edges spread it:
    # measured max/min 1.40)
    h = ref[2]["smoothing_length"]
    assert h.max() / h.min() > 1.2
    for p in (2, 3):
        assert_same(ref, last_state(tmp_path / f"p{p}"))
    if not resume:
        return
    assert_same(ref, last_state(half))
