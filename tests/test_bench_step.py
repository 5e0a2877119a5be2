"""``psph bench step``: the whole-step benchmark runs, writes its JSON, counts its pairs right."""
import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from psph.bench_step import measure_step, step_scene
from psph.cli import main
from psph.scene import SceneError

#: 8^3 particles, 40 neighbours: the support (2.1 spacings) stays under half the box
N, NB, STEPS = 512, 40, 2


def periodic_pairs(pos, radius):
    """Ordered pairs (i, j != i) closer than ``radius`` in the unit periodic box (k-d tree)."""
    tree = cKDTree(np.mod(pos, 1.0), boxsize=1.0)
    return int(tree.count_neighbors(tree, radius)) - len(pos)


@pytest.mark.parametrize("kernel,keep", [("wendland_c2", True), ("gasper", True),
                                         ("gasper", False)])
def test_bench_step_pair_counts_equal_a_kd_tree_neighbour_count(kernel, keep, monkeypatch):
    # given the benchmark's jittered periodic lattice, when a few steps are measured (the
    # force pass reading the density pass's rows, or, with nothing kept, selecting its
    # own, whose pairs the benchmark then counts itself)
    if not keep:
        import psph.simulation as sim_module
        monkeypatch.setattr(sim_module, "KEEP_ROWS", 0)
    record, sim = measure_step(step_scene(3, N, kernel, 3.0, NB), STEPS)
    # then each pass of the last step counted exactly the pairs that a periodic
    # k-d tree finds within the support at the final positions (the last force
    # evaluation ran there; the closing kick moves no particle)
    radius = sim.physics.kernel.radius(sim.scene.kernel.h)
    expected = periodic_pairs(sim.store["position"], radius)
    last = record["per_step"][-1]
    assert last["density_pairs"] == expected
    assert last["force_pairs"] == expected
    assert last["density_calls"] == last["force_calls"] == 1
    assert 0.8 * NB < record["mean_neighbours"] < 1.1 * NB


def test_bench_step_command_writes_positive_figures(tmp_path, capsys):
    # given a tiny lattice, when psph bench step runs
    rc = main(["bench", "step", "--dim", "3", "--n", str(N), "--kernel", "wendland_c2",
               "--steps", str(STEPS), "--neighbours", str(NB), "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    # then it prints the figures and writes them to JSON, all positive
    for words in ("particle updates per second", "density pass pairs per second",
                  "force pass pairs per second", "outside the two loops", "per particle"):
        assert words in out
    doc = json.loads((tmp_path / f"step_3d_wendland_c2_n{N}.json").read_text())
    r = doc["result"]
    for key in ("particle_updates_per_s", "density_pairs_per_s", "force_pairs_per_s",
                "particle_updates_per_wall_s", "median_step_cpu_s", "peak_rss_bytes"):
        assert r[key] > 0, key
    assert 0.0 < r["outside_loops_share"] < 1.0
    assert r["peak_bytes_per_particle"] >= 0.0
    assert len(r["per_step"]) == STEPS and r["n_particles"] == N
    assert doc["machine"]["cpu_model"] and doc["settings"]["kernel"] == "wendland_c2"
    # and its pair counts are those of the same measurement made directly (the
    # benchmark is deterministic), which the k-d tree test above checks
    record, _ = measure_step(step_scene(3, N, "wendland_c2", 3.0, NB), STEPS)
    assert [s["force_pairs"] for s in r["per_step"]] == \
        [s["force_pairs"] for s in record["per_step"]]


@pytest.mark.parametrize("argv,fragment", [
    (["--n", "500"], "needs a perfect cube, e.g. 343, 512, 729"),
    (["--n", "64"], "too small for 100 neighbours"),
    (["--n", "512", "--kernel", "wendland"], "accepted values are 'cubic'"),
])
def test_bench_step_refuses_a_lattice_it_cannot_build(capsys, argv, fragment):
    rc = main(["bench", "step", "--dim", "3", *argv, "--out", "/nonexistent/x"])
    assert rc == 2 and fragment in capsys.readouterr().err


def test_step_scene_sets_h_for_the_requested_neighbours():
    s = step_scene(3, 27000, "cubic", neighbours=58)
    # (4 pi / 3) (2 h / dx)^3 = 58
    assert abs(4 * np.pi / 3 * (2 * s.kernel.h * 30) ** 3 - 58) < 1e-9
    with pytest.raises(SceneError):
        step_scene(2, 50, "cubic")
