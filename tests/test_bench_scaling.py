"""``psph bench scaling``: the log-log fit, the lattice sizes, the CSV and sidecar it writes
(with the measurement stubbed: no timing here), bad arguments refused before any run."""
import math

import numpy as np
import pytest

from psph.bench_scaling import (COLUMNS, fit_power_law, lattice_side, read_rows, run_scaling,
                                summarise)
from psph.cli import main

SIZES = (10_000, 30_000, 100_000, 300_000, 1_000_000)


def test_fit_recovers_an_exact_power_law_and_a_noisy_one_within_its_noise():
    # given t = c N^a exactly on the benchmark's sizes
    n = np.array(SIZES, dtype=float)
    a, c = fit_power_law(n, 2.5e-6 * n**1.07)
    # then the fit returns a and c to rounding
    assert abs(a - 1.07) < 1e-12 and abs(c / 2.5e-6 - 1.0) < 1e-10
    # and with +-5 % multiplicative noise the slope over two decades moves by at most
    # 2 * log(1.05 / 0.95) / log(100) = 0.044 (the extreme points' worst case)
    noise = np.array([1.05, 0.95, 1.03, 0.97, 0.95])
    a_noisy, _ = fit_power_law(n, 2.5e-6 * n**1.07 * noise)
    assert abs(a_noisy - 1.07) < 2 * math.log(1.05 / 0.95) / math.log(100.0)


@pytest.mark.parametrize("n, t, words", [
    ([1e4, 1e4], [1.0, 2.0], "two distinct"),
    ([1e4, 1e5], [1.0, 0.0], "positive"),
    ([1e4, 1e5], [1.0, float("nan")], "positive"),
    ([1e4, 1e5, 1e6], [1.0, 2.0], "one length"),
])
def test_fit_refuses_what_a_log_log_fit_cannot_take(n, t, words):
    with pytest.raises(ValueError, match=words):
        fit_power_law(n, t)


def test_each_size_becomes_the_nearest_cube():
    assert [lattice_side(n) for n in SIZES] == [22, 31, 46, 67, 100]
    assert [lattice_side(n) for n in (1, 8, 9, 26, 27, 28)] == [1, 2, 2, 3, 3, 3]


def fake_measure(kernel, n, steps, neighbours, cutoff):
    """A point whose CPU time is 3e-6 N^1.04 s and memory 600 + 1e5 / N bytes per particle."""
    k = lattice_side(n)
    npart = k**3
    t = 3e-6 * npart**1.04 * (1.0 if kernel == "gasper" else 0.5)
    return {"kernel": kernel, "cutoff_l": 3.0, "n_target": n, "n_particles": npart,
            "n_per_axis": k, "h_over_dx": 0.96, "mean_neighbours": 93.0, "steps": steps,
            "cpu_s_per_step": t, "cpu_s_per_step_min": 0.9 * t, "cpu_s_per_step_max": 1.2 * t,
            "wall_s_per_step": 1.5 * t, "updates_per_cpu_s": npart / t,
            "updates_per_wall_s": npart / (1.5 * t), "outside_loops_share": 0.2, "setup_s": 1.0,
            "peak_rss_mib": 190 + 600 * npart / 2**20, "baseline_rss_mib": 190.0,
            "bytes_per_particle": 600.0 + 1e5 / npart}


def test_run_writes_one_row_per_run_the_fit_and_the_acceptance_lines(tmp_path):
    # given two kernels, three sizes, two repeats, and a measurement with a known exponent
    seen = []

    def measure(*args):
        seen.append(args[:2])
        return fake_measure(*args)

    csv_path, rows = run_scaling(["gasper", "cubic"], [10_000, 100_000, 30_000], steps=3,
                                 repeats=2, out_dir=str(tmp_path), measure=measure,
                                 inventory=False, echo=lambda s: None, command="test")
    # then the runs went one at a time, sizes ascending, repeats interleaved
    assert seen == [(k, n) for _ in range(2) for n in (10_000, 30_000, 100_000)
                    for k in ("gasper", "cubic")]
    # and the CSV holds every run with every column, numbers read back as written
    back = read_rows(csv_path)
    assert len(back) == 12 and list(back[0]) == COLUMNS
    assert [r["repeat"] for r in back] == [0.0] * 6 + [1.0] * 6
    assert back[0]["n_particles"] == 22**3 and back[0]["cpu_s_per_step"] == \
        pytest.approx(rows[0]["cpu_s_per_step"], rel=1e-5)
    assert all(r["load_before"] >= 0.0 for r in back)
    # and the fit of the medians over the repeats is the exponent put in
    s = summarise(back)
    assert s["gasper"]["a_cpu"] == pytest.approx(1.04, abs=1e-5)
    assert s["cubic"]["a_cpu"] == pytest.approx(1.04, abs=1e-5)
    assert s["gasper"]["n"] == [22**3, 31**3, 46**3]
    # and the sidecar states the criteria as measured, the plot exists
    text = (tmp_path / "step_scaling.txt").read_text()
    assert "command: test" in text
    assert "gasper: a = 1.040 <= 1.1: yes; 601 B per particle at N = 97336 <= 1024: yes" in text
    assert (tmp_path / "step_scaling.png").stat().st_size > 0


def test_bad_arguments_are_refused_before_any_run(tmp_path, capsys):
    for argv, words in [(["--kernels", "nope"], "accepted values are"),
                        (["--sizes", "100", "10000"], "too small for 100 neighbours"),
                        (["--sizes", "10000", "10100"], "two different lattices")]:
        rc = main(["bench", "scaling", *argv, "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert rc == 2 and words in err, (argv, err)
    assert not list(tmp_path.iterdir())
