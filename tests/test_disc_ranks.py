"""The quick discs (injection, accretion, ejection, merging) bitwise on 1, 2 and 3 ranks.

Each test is one ``mpirun -n 3`` job (tests/mpirun_cli.py: the runs on 1, 2 and
3 ranks, then the stopped run and its resume, one after the other), which starts
psph once per rank instead of once per rank of every run.

200 steps each; the viscous one with its spheres and merging distance set so
that every kind of event happens within them (``BUSY``).

Particles are created and removed as functions of global state (docs/architecture.md section 4):
ids from the injectors' formula, removal by position, merges by mutual nearest
pairs.  A run stopped half way and resumed on another rank count continues
bit for bit.
"""
import os

import numpy as np
import pytest

from mpirun_cli import MPIRUN, psph_phases
from psph.io.snapshot import read_snapshot
from psph.io.statistics import read_statistics

STATE = ("position", "velocity", "density", "internal_energy", "mass")
pytestmark = pytest.mark.skipif(MPIRUN is None, reason="no mpirun")


def last_snapshot(out):
    snaps = sorted(f for f in os.listdir(out) if f.startswith("snapshot_"))
    snap = read_snapshot(os.path.join(out, snaps[-1]))
    order = np.argsort(snap["ids"])
    return snap, {k: snap[k][order] for k in STATE + ("ids",)}


def assert_same(a, b):
    (sa, fa), (sb, fb) = a, b
    assert sa.step == sb.step and sa.time == sb.time
    assert np.array_equal(fa["ids"], fb["ids"])
    for k in STATE:
        assert np.array_equal(fa[k], fb[k]), k


#: the quick viscous disc squeezed so that 200 steps see every event: the spheres close
#: in on the injectors (ejection from the first steps, accretion after ~0.4 time units),
#: injectors refill at half a spacing and pairs closer than 0.6 h merge
BUSY = ["--set", "boundaries.accretion_radius=0.35", "--set", "boundaries.outer_radius=0.45",
        "--set", "physics.merge_distance=0.6", "--set", "injection.h_min=0.5"]


#: the cooled disc with beta cooling instead of the locally isothermal gas (both run the
#: thermal term's kicks; the rate injector adds the particles)
BETA = ["--set", "eos.type=ideal", "--set", "cooling.kind=beta", "--set", "cooling.beta=0.2"]


@pytest.mark.slow
@pytest.mark.parametrize("scene, steps, extra", [("disc_inviscid", 200, []),
                                                 ("disc_viscous", 200, BUSY),
                                                 ("disc_cooled", 400, []),
                                                 ("disc_cooled", 400, BETA)])
def test_quick_disc_bitwise_on_1_2_3_ranks_and_resumed(tmp_path, scene, steps, extra):
    base = ["run", f"jobs/{scene}.toml", "--preset", "quick", "--steps", str(steps),
            "--overwrite", *extra]
    ref_dir, half = tmp_path / "p1", tmp_path / "half"
    # straight on 1, 2 and 3 ranks; stopped half way on 3 ranks, resumed on 2
    psph_phases([[(1, base + ["--out", ref_dir])], [(2, base + ["--out", tmp_path / "p2"])],
                 [(3, base + ["--out", tmp_path / "p3"])],
                 [(3, ["run", f"jobs/{scene}.toml", "--preset", "quick", "--steps",
                       steps // 2, "--overwrite", "--out", half, *extra])],
                 [(2, ["resume", half, "--steps", steps])]])
    ref = last_snapshot(ref_dir)
    stats = read_statistics(ref_dir / "statistics.csv")
    # the run creates particles and has a disc forming
    # (the cooled disc's stream starts empty and its dt_max is 3e-4: 400 steps hold about
    # 18 particles; the cone scenes fill their 16 injectors at once)
    assert ref[0].step == steps and stats["injected_count"][-1] > (14 if scene == "disc_cooled" else 16)
    if scene == "disc_cooled":
        # the thermodynamics removed (or added) energy
        assert stats["radiated_energy"][-1] != 0.0
    if extra is BUSY:
        # injection, accretion, ejection and merging all happened
        for k in ("accreted_count", "ejected_count", "merged_count"):
            assert stats[k][-1] > 0, k
    for p in (2, 3):
        assert_same(ref, last_snapshot(tmp_path / f"p{p}"))
    # stopped half way on 3 ranks, resumed on 2: the straight run's bits
    assert_same(ref, last_snapshot(half))


def newest_checkpoint_counters(out):
    import glob

    import h5py

    with h5py.File(sorted(glob.glob(os.path.join(out, "checkpoints", "*.h5")))[-1]) as f:
        return dict(f["Counters"].attrs)


def checkpoint_counters(out, step):
    import h5py

    from psph.io.checkpoint import checkpoint_name

    with h5py.File(os.path.join(out, "checkpoints", checkpoint_name(step))) as f:
        return dict(f["Counters"].attrs)


#: block time steps: the quick viscous disc with BUSY's spheres to t = 0.3 (581 substeps:
#: injection, accretion, ejection, limiter wake-ups; levels 0..4), and with all of BUSY
#: to t = 0.12 (62 substeps) for merging
@pytest.mark.slow
@pytest.mark.parametrize("end, stop, extra, events", [
    (0.3, 293, BUSY[:4], ("injected_count", "accreted_count", "ejected_count", "block_woken")),
    (0.12, 31, BUSY, ("injected_count", "ejected_count", "merged_count"))])
def test_block_steps_bitwise_on_1_2_3_ranks_and_resumed_inside_a_cycle(tmp_path, end, stop,
                                                                       extra, events):
    base = ["run", "jobs/disc_viscous.toml", "--preset", "quick", "--end-time", str(end),
            "--overwrite", "--set", "time.block_steps=true", *extra]
    ref_dir, half = tmp_path / "p1", tmp_path / "half"
    # straight on 1, 2 and 3 ranks; stopped inside a cycle on 3 ranks, resumed on 2
    psph_phases([[(1, base + ["--out", ref_dir])], [(2, base + ["--out", tmp_path / "p2"])],
                 [(3, base + ["--out", tmp_path / "p3"])],
                 [(3, base + ["--steps", stop, "--out", half])],
                 [(2, ["resume", half])]])
    # the checkpoint the resume started from (kept: checkpoint.keep = 3) is inside a cycle
    assert checkpoint_counters(half, stop)["block_tick"] != 0
    ref = last_snapshot(ref_dir)
    c = newest_checkpoint_counters(ref_dir)
    for k in events:
        assert c[k] > 0, k
    assert ref[0].time == end
    for p in (2, 3):
        assert_same(ref, last_snapshot(tmp_path / f"p{p}"))
    # and so are the open-system and block counters of the last checkpoint (the wake-ups
    # and active updates are sums over the ranks)
    counted = [k for k in c if k.endswith("_count") or k in ("block_woken", "block_active")]
    for p in (2, 3):
        other = newest_checkpoint_counters(tmp_path / f"p{p}")
        assert {k: other.get(k) for k in counted} == {k: c[k] for k in counted}, p
    # stopped inside a cycle on 3 ranks, resumed on 2: the straight run's bits
    assert_same(ref, last_snapshot(half))
