"""``psph bench tradeoff``: the quick sweep writes its rows, an error figure checks out, bad
arguments get one clear line."""
import itertools
import math

import numpy as np
import pytest

from psph.bench_tradeoff import (COLUMNS, VARIANTS, TradeoffError, lattice_bias, pareto_front,
                                 points, read_rows)
from psph.cli import main


@pytest.fixture(scope="module")
def quick_sweep(tmp_path_factory):
    """The quick sweep of two kernels, one cutoff, one h/dx, run once for the module."""
    out = tmp_path_factory.mktemp("tradeoff")
    rc = main(["bench", "tradeoff", "--quick", "--kernels", "cubic", "gaussian",
               "--cutoffs", "3", "--h-over-dx", "1", "--out", str(out)])
    return rc, out


def cubic_spline_3d(r, h):
    """M4 in 3D written out (Monaghan 1992), independent of psph.kernels."""
    q = r / h
    w = np.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3,
                 np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0))
    return w / (math.pi * h**3)


def test_quick_sweep_writes_one_row_per_point_and_its_sidecar(quick_sweep):
    # given the quick sweep of cubic and gaussian (l = 3) at h = dx
    rc, out = quick_sweep
    assert rc == 0
    # then the CSV has exactly the two points, every column, and the header names the command
    rows = read_rows(out / "tradeoff_quick.csv")
    assert math.isnan(rows[0]["cutoff_l"]) and rows[1]["cutoff_l"] == 3.0
    assert [r["kernel"] for r in rows] == ["cubic", "gaussian"]
    assert all(r["h_over_dx"] == 1.0 and r["neighbour_cap"] == "none" for r in rows)
    assert list(rows[0]) == COLUMNS
    head = (out / "tradeoff_quick.csv").read_text().splitlines()[:7]
    assert any(line.startswith("# command: psph bench tradeoff") for line in head)
    assert "load average at end" in (out / "tradeoff_quick.txt").read_text()
    for r in rows:
        # every figure measured (support 2 and 3 dx fit the quick 8^3 lattice) ...
        for key in ("sod_l1_rho", "wave_1d", "wave_3d", "bias_1d", "bias_3d", "box_drift",
                    "cost_s_per_particle_step", "neighbours_per_particle"):
            assert math.isfinite(r[key]), (r["kernel"], key)
        assert r["note"] == ""
        # ... and the row names the command that reproduces it
        assert r["command"].startswith(f"psph bench tradeoff --quick --kernels {r['kernel']}")
        # the Sod error of a resolved tube is a few per cent, the sound speed within 5 %
        assert 0.0 < r["sod_l1_rho"] < 0.2
        assert abs(r["wave_1d"] - 1.0) < 0.05
    # cubic at h = dx: 4/3 pi 2^3 = 33.5 lattice cells in the support, jittered
    assert 25 < rows[0]["neighbours_per_particle"] < 40
    for name in ("sod", "wave1d", "wave3d", "bias3d"):
        assert (out / f"tradeoff_quick_{name}.png").stat().st_size > 1000


def test_lattice_bias_of_the_cubic_spline_at_h_dx_equals_a_direct_sum(quick_sweep):
    # given the quick sweep's 3D bias of the cubic spline on the perfect 8^3 lattice, h = dx
    _, out = quick_sweep
    row = read_rows(out / "tradeoff_quick.csv")[0]
    # when the density of one lattice particle is summed directly over the lattice
    # offsets within the support (every particle of a periodic lattice sees the same)
    k = 8
    dx = 1.0 / k
    offsets = np.array(list(itertools.product(range(-2, 3), repeat=3)), dtype=float)
    rho = dx**3 * cubic_spline_3d(np.linalg.norm(offsets, axis=1) * dx, dx).sum()
    # then the CSV (6 significant digits) and the function agree with it
    assert row["bias_3d"] == pytest.approx(rho - 1.0, rel=1e-5)
    assert lattice_bias("cubic", None, 1.0, 3, k) == pytest.approx(rho - 1.0, rel=1e-12)
    # and in 1D the cubic spline at h = dx sums to exactly 1: 2/3 (1 + 2 * 1/4)
    assert abs(row["bias_1d"]) < 1e-14


def test_an_unknown_kernel_gets_one_line_listing_the_accepted_ones(capsys):
    # when a kernel name is misspelt
    rc = main(["bench", "tradeoff", "--quick", "--kernels", "cubic", "wendland", "--out",
               "/nonexistent/never-written"])
    # then psph says so in one line that lists every accepted name, and runs nothing
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert "'wendland'" in err and all(name in err for name in VARIANTS)


@pytest.mark.parametrize("argv", [["--h-over-dx", "0"], ["--cutoffs", "-3"]])
def test_a_non_positive_cutoff_or_h_over_dx_is_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["bench", "tradeoff", "--quick", *argv])
    assert stop.value.code == 2
    assert "must be a positive finite" in capsys.readouterr().err


def test_points_sweep_the_cutoff_only_for_truncated_kernels():
    pts = points(["cubic", "gasper"], [2, 4], [1, 2])
    assert pts == [("cubic", None, 1.0, 0), ("cubic", None, 2.0, 0), ("gasper", 2.0, 1.0, 0),
                   ("gasper", 2.0, 2.0, 0), ("gasper", 4.0, 1.0, 0), ("gasper", 4.0, 2.0, 0)]
    # the full default sweep: 4 compact kernels x 4 h/dx + 3 truncated x 6 l x 4 h/dx
    assert len(points()) == 16 + 72
    # neighbour caps multiply the points; 0 is no cap
    assert points(["gasper"], [3], [1], [0, 40, 60]) == [("gasper", 3.0, 1.0, c)
                                                         for c in (0, 40, 60)]
    with pytest.raises(TradeoffError, match="positive"):
        points(["gaussian"], [float("nan")], [1.0])
    with pytest.raises(TradeoffError, match="--caps"):
        points(["gaussian"], [3], [1.0], [-1])


def test_pareto_front_keeps_the_points_nothing_beats_on_both_axes():
    cost = [1.0, 2.0, 2.0, 3.0, 4.0, 0.5]
    err = [0.5, 0.4, 0.6, 0.45, 0.1, 0.9]
    # (2, 0.6) loses to (2, 0.4), (3, 0.45) to (2, 0.4)
    assert pareto_front(cost, err) == [5, 0, 1, 4]


def test_box_drift_of_the_cubic_spline_equals_the_quick_sph_box(quick_sweep, tmp_path):
    # given the quick sweep's cubic point at h = dx and the quick box run as a user would
    # run classical SPH on it
    from psph.analysis.freeedge import box_summary
    from psph.run import run_scene
    from psph.scene import load_scene

    _, out = quick_sweep
    cubic = read_rows(out / "tradeoff_quick.csv")[0]
    from psph.bench_tradeoff import BOX_SCENE

    scene = load_scene(BOX_SCENE, "quick", ["kernel.scheme=sph"])
    run_scene(scene, str(tmp_path / "box"), progress=False)
    # then the sweep's box drift is that run's (the same scene: the scheme override must
    # not undo the sweep's kernel keys); CSV rounding 6 digits; measured 1.34379e-9 both
    direct = box_summary(str(tmp_path / "box"))["drift"]
    assert cubic["box_drift"] == pytest.approx(direct, rel=1e-5)
    assert 1e-10 < abs(direct) < 1e-8
