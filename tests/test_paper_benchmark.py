"""benchmarks/paper.py keeps what earlier runs measured: a run of one scheme of the
free-edge box adds that scheme's history to the box's CSV and plots instead of
replacing every other scheme's (docs/paper.md)."""
import csv
import os

import numpy as np

from benchmark_module import load_benchmark


def _fake_run(path):
    os.makedirs(path)
    with open(os.path.join(path, "statistics.csv"), "w") as f:
        f.write("step,time\n0,0.0\n")
    return str(path)


def test_a_one_scheme_box_run_keeps_the_other_schemes_history(tmp_path, monkeypatch):
    paper = load_benchmark("paper")
    runs = {s: _fake_run(tmp_path / s) for s in ("sph", "gasper", "gasper+volume")}
    drift = {"sph": 1.5, "gasper": 0.25, "gasper+volume": 0.5}

    def energy_history(run_dir):
        scheme = os.path.basename(run_dir)
        return {"time": np.array([0.0, 1.0]), "drift": np.array([0.0, drift[scheme]])}

    monkeypatch.setattr(paper.freeedge, "energy_history", energy_history)
    monkeypatch.setattr(paper.freeedge, "front_history",
                        lambda run_dir: {"time": np.array([1.0]), "front": np.array([2.0]),
                                         "top": np.array([3.0])})
    monkeypatch.setattr(paper, "RESULTS", str(tmp_path))
    # earlier rows of the CSV: sph and the volume form on disk, one failed, one deleted
    rows = [{"test": "box", "scheme": "gasper+volume", "status": "reused",
             "run_dir": runs["gasper+volume"]},
            {"test": "box", "scheme": "sph", "status": "ran", "run_dir": runs["sph"]},
            {"test": "box", "scheme": "asph", "status": "failed (rc 1)",
             "run_dir": runs["sph"]},
            {"test": "box", "scheme": "gasper_paper", "status": "ran",
             "run_dir": str(tmp_path / "deleted")},
            {"test": "sod_a", "scheme": "sph", "status": "ran", "run_dir": runs["sph"]}]
    found = paper._all_box_runs(rows, {"gasper": runs["gasper"]})
    assert list(found) == ["sph", "gasper", "gasper+volume"]
    assert found == runs

    with open(paper.write_box_history(found, quick=True), newline="") as f:
        kept = [r for r in csv.DictReader(f) if r["kind"] == "energy_drift"]
    assert {(r["scheme"], float(r["value"])) for r in kept if float(r["time"]) == 1.0} == \
        {(s, d) for s, d in drift.items()}
