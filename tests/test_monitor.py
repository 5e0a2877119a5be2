"""The statistics monitor against independent recomputations.

Given the closed Sod tube run to its end, when the energy is recomputed from
the first and last snapshots, then the monitor's relative energy error agrees
to 1e-12; the energy error propagator is the budget's rate of change over E;
the open-system error subtracts what came in and what went out.
"""
import os
from types import SimpleNamespace

import numpy as np
import pytest

from psph.io.snapshot import read_snapshot
from psph.io.statistics import COLUMNS, StatisticsMonitor, read_statistics
from psph.run import run_scene
from psph.scene import load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def energy(snap):
    m, v, u = snap["mass"], snap["velocity"], snap["internal_energy"]
    return float(np.sum(0.5 * m * np.sum(v * v, axis=1)) + np.sum(m * u))


@pytest.fixture(scope="module")
def sod_run(tmp_path_factory):
    sc = load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick", ["scene.end_time=8.0"])
    out = str(tmp_path_factory.mktemp("sod"))
    summary = run_scene(sc, out, progress=False, overwrite=True)
    return summary, read_statistics(os.path.join(out, "statistics.csv"))


def test_energy_error_equals_recomputation_from_snapshots(sod_run):
    summary, stats = sod_run
    first, last = (read_snapshot(p) for p in (summary.snapshots[0], summary.snapshots[-1]))
    e0, e1 = energy(first), energy(last)
    assert last.time == stats["time"][-1] == summary.time
    assert abs(stats["energy_error"][-1] - (e1 - e0) / abs(e0)) < 1e-12
    assert abs(stats["energy_error"][-1]) > 1e-9  # a real, measurable error is compared
    assert stats["energy_budget_error"][-1] == pytest.approx(e1 - e0, rel=1e-9, abs=1e-12)


def test_columns_and_closed_system_budget(sod_run):
    _, stats = sod_run
    assert tuple(stats) == COLUMNS
    for c in ("injected_mass", "injected_energy", "accreted_mass", "ejected_energy",
              "lx", "ly", "lz"):
        assert not any(stats[c]), c
    assert max(stats["momentum_error"]) < 1e-12
    assert np.ptp(stats["mass"]) == 0.0


def test_energy_error_propagator_is_the_budget_rate_over_e(sod_run):
    _, s = sod_run
    t, e = np.array(s["time"]), np.array(s["total"])
    expect = np.diff(e) / np.diff(t) / np.abs(e[1:])
    assert np.allclose(s["energy_error_rate"][1:], expect, rtol=1e-9, atol=1e-15)
    assert s["energy_error_rate"][0] == 0.0


class _Domain:
    def sum(self, x):
        return np.asarray(x, dtype=float).copy()


def _fake_sim(total, counters, time, step):
    s = {"mass": np.ones(1), "position": np.array([[1.0, 0.0, 0.0]]),
         "velocity": np.array([[0.0, 2.0, 0.0]])}
    store = type("S", (), {"n": 1, "__getitem__": lambda self, k: s[k]})()
    totals = {"n": 1, "mass": 1.0, "kinetic": total, "thermal": 0.0, "potential": 0.0,
              "total": total, "momentum": np.zeros(3), "momentum_gas": np.zeros(3),
              "momentum_scale": np.ones(3)}
    return SimpleNamespace(totals=lambda: totals, counters=counters, time=time, step_count=step,
                           dt=0.1, wall_impulse=np.zeros(3), store=store, domain=_Domain())


def test_open_system_error_subtracts_energy_in_and_out():
    mon = StatisticsMonitor(None, 1)
    mon.record(_fake_sim(10.0, {}, 0.0, 0))
    c = {"injected_energy": 5.0, "accreted_energy": 1.5, "ejected_energy": 0.5,
         "injected_mass": 2.0}
    row = mon.record(_fake_sim(13.25, c, 2.0, 1))
    assert row["energy_budget_error"] == pytest.approx(13.25 - 10.0 - (5.0 - 2.0))
    assert row["energy_error"] == pytest.approx(0.25 / 15.0)
    assert row["energy_error_rate"] == pytest.approx(0.25 / 2.0 / 13.25)
    assert row["injected_mass"] == 2.0
    assert row["lz"] == pytest.approx(2.0)  # m r x v = 1 * (1,0,0) x (0,2,0)


def test_monitor_rows_against_totals_summed_here_step_by_step():
    # given the quick Sod tube stepped by hand, the monitor recording every step
    from psph.simulation import Simulation

    sim = Simulation(load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick"))
    mon = StatisticsMonitor(None, 1)
    rows, energy_here, clock, momentum_here = [], [], [0.0], []
    for k in range(40):
        if k:
            clock.append(clock[-1] + sim.step())
        rows.append(mon.record(sim))
        s = sim.store
        m, v, u = s.active("mass"), s.active("velocity"), s.active("internal_energy")
        energy_here.append(float(np.sum(0.5 * m * np.sum(v * v, axis=1)) + np.sum(m * u)))
        momentum_here.append(float(np.sum(m * v[:, 0])))
    # then each row's totals are the sums over the particles, its clock the dts taken,
    # and its error and error rate the formulas of psph.io.statistics applied to them
    e = np.array(energy_here)
    t = np.array(clock)
    assert np.allclose([r["total"] for r in rows], e, rtol=1e-13)
    assert np.allclose([r["time"] for r in rows], t, rtol=1e-13, atol=0)
    assert np.allclose([r["px"] for r in rows], momentum_here, rtol=0, atol=1e-13)
    assert np.allclose([r["energy_error"] for r in rows], (e - e[0]) / abs(e[0]),
                       rtol=1e-9, atol=1e-15)
    rate = np.diff(e) / np.diff(t) / np.abs(e[1:])
    assert np.allclose([r["energy_error_rate"] for r in rows[1:]], rate, rtol=1e-9, atol=1e-15)
    assert np.abs(rate).max() > 1e-7  # a real, measurable rate is compared
