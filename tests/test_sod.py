"""Physics of the 1D shock tubes: conservation, entropy, errors against the exact solution."""
import os

import numpy as np
import pytest

from psph.analysis.shocktube import compare_snapshot, exact_for_snapshot, l1_errors
from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics
from psph.run import run_scene
from psph.scene import load_scene

JOBS = os.path.join(os.path.dirname(__file__), "..", "jobs")


def run(tmp_path_factory, scene_name, *sets, preset=None):
    scene = load_scene(os.path.join(JOBS, f"{scene_name}.toml"), preset=preset, overrides=sets)
    out = tmp_path_factory.mktemp(scene_name)
    summary = run_scene(scene, str(out), progress=False)
    first, last = read_snapshot(summary.snapshots[0]), read_snapshot(summary.snapshots[-1])
    return summary, first, last, read_statistics(os.path.join(out, "statistics.csv"))


@pytest.fixture(scope="module", params=["cubic", "gaussian", "gasper"])
def sod_run(request, tmp_path_factory):
    # the paper's layout (2001 particles, h = 0.05) for every kernel
    return request.param, *run(tmp_path_factory, "sod_a", f"kernel.type={request.param}")


def test_total_momentum_is_conserved_to_round_off(sod_run):
    # gas momentum plus the impulse taken by the fixed walls is the conserved total
    kernel, summary, first, last, stats = sod_run
    err = np.array(stats["momentum_error"])
    assert err.max() < 1e-12, (kernel, err.max())


def test_total_energy_of_the_closed_tube_is_conserved(sod_run):
    kernel, summary, first, last, stats = sod_run
    e = np.array(stats["total"])
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-4, kernel
    # and the monitor's own column says the same
    assert max(abs(x) for x in stats["energy_error"]) < 1e-4


def test_entropy_does_not_decrease_through_the_shock(sod_run):
    # given particles that started right of the diaphragm and now lie behind the shock
    kernel, summary, first, last, stats = sod_run
    sol = exact_for_snapshot(last)
    gamma = last.scene["eos"]["gamma"]
    h = last.scene["kernel"]["h"]
    x0 = first["position"][:, 0]
    v1 = last["velocity"][:, 0]
    # "behind the shock": set in motion (the shock is the only wave right of the contact)
    shocked = (x0 > sol.x0 + 4 * h) & (v1 > 0.5 * sol.u_star)
    assert shocked.sum() > 50
    a0 = first["pressure"] / first["density"] ** gamma
    a1 = last["pressure"] / last["density"] ** gamma
    # then their entropy function p / rho^gamma has not decreased
    assert np.all(a1[shocked] >= a0[shocked] * (1 - 1e-9)), kernel
    # and every particle of the tube keeps or gains entropy to within 0.5 %
    # (the smoothed density jump at the diaphragm starts slightly off the initial states)
    moving = ~last["fixed"]
    assert np.min(a1[moving] / a0[moving]) > 0.995, kernel
