"""The 3D Sod tube against the exact solution, with the global step and with block steps.

Given the quick 3D tube (jobs/sod_3d.toml --preset quick: 4 200 particles,
cubic spline, to t = 0.12, before any wave reaches the walls), when it is
compared with the exact Riemann solution of its states in the window
[0.08, 0.36] (L1 over the window's volume, shock located on the layer-mean
density), then the global step's density L1 is the measured 0.0355 (within
0.04) and its shock within 0.5 h of the exact one, and with block steps the L1
errors are within 5 % of the global step's and the energy error within a
factor 2 (issue 11's acceptance for the 3D tube).
"""
import dataclasses
import os

import pytest

from psph.analysis.shocktube import l1_errors, shock_summary
from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics
from psph.run import run_scene
from psph.scene import load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WINDOW = (0.08, 0.36)


@pytest.fixture(scope="module")
def tubes(tmp_path_factory):
    out = {}
    for block in (False, True):
        run_dir = str(tmp_path_factory.mktemp(f"sod3d_block_{block}"))
        scene = load_scene(os.path.join(ROOT, "jobs", "sod_3d.toml"), "quick",
                           ["kernel.scheme=sph", f"time.block_steps={str(block).lower()}"])
        run_scene(scene, run_dir, progress=False)
        snap = read_snapshot(os.path.join(run_dir, "snapshot_0001.h5"))
        stats = read_statistics(os.path.join(run_dir, "statistics.csv"))
        out[block] = (snap, l1_errors(snap, WINDOW), stats["energy_error"][-1])
    return out


def test_global_step_against_the_exact_solution(tubes):
    snap, errors, _ = tubes[False]
    assert snap.time == pytest.approx(0.12, abs=1e-12)
    # measured 0.0355 (density) and 0.0379 (internal energy) on this set-up
    assert errors["density"] < 0.04 and errors["internal_energy"] < 0.042
    shock = shock_summary(snap)
    assert abs(shock["offset_h"]) < 0.5      # measured -0.21 h


def test_block_steps_match_the_global_step(tubes):
    _, glob, e_glob = tubes[False]
    _, block, e_block = tubes[True]
    for q in ("density", "internal_energy", "pressure", "velocity"):
        assert abs(block[q] / glob[q] - 1.0) < 0.05, q
    assert abs(e_block) <= 2.0 * abs(e_glob)


def test_a_3d_snapshot_of_another_setup_is_refused(tubes):
    snap = tubes[False][0]
    text = snap.scene_text.replace('kind = "shock_tube_3d"', 'kind = "shock_tube"')
    assert text != snap.scene_text
    snap = dataclasses.replace(snap, scene_text=text)
    with pytest.raises(ValueError, match="has dimension 3; setup.kind = 'shock_tube' is 1D"):
        l1_errors(snap, WINDOW)
