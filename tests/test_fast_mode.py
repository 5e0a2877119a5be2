"""The fast reproducibility mode (``[parallel] reproducibility = "fast"``).

Each pair once with fastmath sums (psph.physics.pairs_once): the same pair set
and the same equations as the bitwise gather loops, so one evaluation agrees
with them to round-off, not to the last bit; pairs add equal and opposite
forces, so momentum is conserved to round-off.
"""
import os

import h5py
import numpy as np
import pytest

from psph.scene import SceneError, load_scene, resolve
from psph.simulation import SimulationError, Simulation

JOBS = os.path.join(os.path.dirname(__file__), "..", "jobs")
FIELDS = ("density", "neighbours", "acceleration", "du_dt", "signal_speed")


def box(kernel, dim, n_per_axis, mode, h, **extra):
    """A periodic jittered lattice with random velocities (the AV is active)."""
    d = {"scene": {"name": "fast", "dimension": dim, "end_time": 1.0},
         "kernel": {"type": kernel, "h": h, "cutoff": 3.0},
         "boundaries": {"periodic": ["x", "y", "z"][:dim]},
         "parallel": {"reproducibility": mode},
         "setup": {"kind": "lattice", "n_per_axis": n_per_axis, "jitter": 0.3, "seed": 3}}
    for key, value in extra.items():
        section, name = key.split(".")
        d.setdefault(section, {})[name] = value
    sim = Simulation(resolve(d, "test"))
    rng = np.random.default_rng(7)
    sim.store["velocity"][:, :dim] = rng.normal(scale=0.2, size=(sim.store.n, dim))
    sim.compute_forces()
    return sim


@pytest.mark.parametrize("kernel, dim, n, h", [("gasper", 3, 12, 0.085), ("cubic", 3, 12, 0.11),
                                               ("gaussian", 2, 24, 0.045),
                                               ("wendland_c2", 1, 64, 0.03)])
def test_one_evaluation_equals_the_bitwise_loops_to_round_off(kernel, dim, n, h):
    # given the same jittered periodic gas in both modes (3D: the specialised copies; 2D,
    # 1D: the generic loop), when density and forces are evaluated once
    a = box(kernel, dim, n, "bitwise", h)
    b = box(kernel, dim, n, "fast", h)
    # then the neighbour counts are identical (same pair set) and every field agrees
    # to 1e-12 of its largest value (measured: <= 5e-15; the sums only run in another order)
    assert np.array_equal(a.store["neighbours"], b.store["neighbours"])
    assert a.store["neighbours"].min() >= 5
    for name in FIELDS[2:] + ("density",):
        x, y = a.store[name], b.store[name]
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(x)), name
    assert np.max(np.abs(a.store["du_dt"])) > 0      # the AV did work


@pytest.mark.parametrize("kernel, dim, n, h", [("gasper", 3, 12, 0.085), ("cubic", 3, 12, 0.11),
                                               ("gaussian", 2, 24, 0.045)])
def test_the_force_pass_on_the_density_pass_rows_equals_its_own_selection(
        kernel, dim, n, h, with_and_without_kept_rows):
    # given the fast mode's density pass keeping each target's half of its pairs (a spy
    # checks it did) and, in a second run, keeping none (the force pass selects them)
    stores = with_and_without_kept_rows(lambda: box(kernel, dim, n, "fast", h), 0)
    a, b = stores
    # then the same pairs are summed: equal neighbour counts and densities (the density
    # pass is the same loop), forces equal to 1e-13 of the largest (r^2 is recomputed
    # from the kept rows under fastmath, which may contract it: measured <= 5e-16)
    assert np.array_equal(a["neighbours"], b["neighbours"])
    assert np.array_equal(a["density"], b["density"])
    for name in FIELDS[2:]:
        x, y = a[name], b[name]
        assert np.max(np.abs(x - y)) <= 1e-13 * np.max(np.abs(x)), name


def test_pairs_conserve_momentum_and_energy_to_round_off():
    # given a fast evaluation of a jittered 3D gas in random motion
    sim = box("gasper", 3, 12, "fast", 0.085)
    s = sim.store
    ma = s["mass"][:, None] * s["acceleration"]
    # then sum m a vanishes to 1e-13 of sum |m a| (each pair adds +F and -F), and the
    # kinetic power balances the heating: sum m (v . a + du/dt) to 1e-13 of the terms
    assert np.max(np.abs(ma.sum(axis=0))) <= 1e-13 * np.abs(ma).sum()
    power = s["mass"] * np.einsum("ij,ij->i", s["velocity"], s["acceleration"])
    heat = s["mass"] * s["du_dt"]
    assert abs(power.sum() + heat.sum()) <= 1e-13 * (np.abs(power).sum() + np.abs(heat).sum())


def test_a_run_records_the_mode_in_its_snapshots(tmp_path):
    # given the quick Sod tube in the fast mode, run to its end
    from psph.run import run_scene

    scene = load_scene(os.path.join(JOBS, "sod_a.toml"), "quick",
                       overrides=["parallel.reproducibility=fast"])
    run_scene(scene, progress=False, out_dir=str(tmp_path / "fast"))
    ref = load_scene(os.path.join(JOBS, "sod_a.toml"), "quick")
    run_scene(ref, progress=False, out_dir=str(tmp_path / "bitwise"))
    snaps = {m: sorted((tmp_path / m).glob("snapshot_*.h5"))[-1] for m in ("fast", "bitwise")}
    # then each snapshot says which mode wrote it, and the densities agree to 1e-10
    # (round-off differences grown over the run's steps; measured ~1e-14)
    rho = {}
    for mode, path in snaps.items():
        with h5py.File(path) as f:
            assert f["Code"].attrs["reproducibility"] == mode
            order = np.argsort(f["PartType0/ParticleIDs"][:])
            rho[mode] = f["PartType0/Densities"][:][order]
    assert np.max(np.abs(rho["fast"] - rho["bitwise"])) <= 1e-10 * np.max(rho["bitwise"])


@pytest.mark.parametrize("key, value", [("kernel.scheme", "asph"),
                                        ("kernel.neighbour_cap", 40),
                                        ("physics.av_switch", "morris_monaghan"),
                                        ("physics.conduction", 1.0),
                                        ("time.block_steps", True)])
def test_settings_the_fast_loops_do_not_run_are_refused(key, value):
    value = repr(value).lower() if isinstance(value, bool) else repr(value)
    with pytest.raises(SceneError, match="reproducibility = 'fast'"):
        load_scene(os.path.join(JOBS, "sod_3d.toml"), "quick",
                   overrides=["parallel.reproducibility=fast", f"{key}={value}"])


def test_smoothing_lengths_that_differ_stop_the_run():
    sim = box("cubic", 3, 8, "fast", 0.16)
    sim.store["smoothing_length"][0] *= 1.01
    with pytest.raises(SimulationError, match="one smoothing length"):
        sim.compute_forces()


LEAK_CHECK = r"""
import sys
import numpy as np
from numba import njit
from psph.neighbours import select_within

@njit(cache=True, fastmath=True)
def fast_caller(x, nc, cand_row, cand_pos, rows, dist2):
    return select_within(x[0], x[1], x[2], 1e30, nc, cand_row, cand_pos, rows, dist2)

rng = np.random.default_rng(5)
n = 4096
cand_pos = np.ascontiguousarray(rng.uniform(-1.0, 1.0, (3, n)))
cand_row = np.arange(n, dtype=np.int64)
x = rng.uniform(-1.0, 1.0, 3)
rows, dist2 = np.empty(n, dtype=np.int64), np.empty(n)
if sys.argv[1] == "fast":
    fast_caller(x, n, cand_row, cand_pos, rows, dist2)   # compiles and caches select_within
else:
    select_within(x[0], x[1], x[2], 1e30, n, cand_row, cand_pos, rows, dist2)
    d = x[:, None] - cand_pos
    ref = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    print(int(np.count_nonzero(dist2 != ref)))
"""


def test_fast_mode_callers_do_not_compile_the_shared_selection_with_fastmath(tmp_path):
    # given an empty numba cache whose first compilation of select_within comes from a
    # cached fastmath function (as the fast mode's loops call it), when a later process's bitwise
    # call loads it from the cache, then r^2 has the unfused bits (dx*dx + dy*dy + dz*dz
    # rounded after each operation) for every one of 4096 candidates (before select_within
    # said fastmath=False, 20 % of a disc's r^2 came out fused after the fast-mode tests)
    import subprocess
    import sys

    script = tmp_path / "leak_check.py"        # a file: a cached caller needs one
    script.write_text(LEAK_CHECK)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    outs = [subprocess.run([sys.executable, str(script), mode], env=env,
                           capture_output=True, text=True, timeout=600, check=True).stdout
            for mode in ("fast", "plain")]
    assert outs[1].strip() == "0"
