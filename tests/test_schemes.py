"""The [kernel] scheme switch and the initial density check (issue 8)."""
import io
import math
import os
import shutil
import subprocess
import sys
import tomllib

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import erfc

from psph.cli import main
from psph.decomposition.serial import SerialDomain
from psph.density_check import initial_density_check, kernel_weight, quantiles
from psph.run import run_scene
from psph.scene import SCHEMES, load_scene, resolve
from psph.simulation import Physics, Simulation

JOBS = os.path.join(os.path.dirname(__file__), "..", "jobs")
SOD = os.path.join(JOBS, "sod_a.toml")

#: rho / rho_true on a perfect lattice, docs/method.md's table
#: (benchmarks/scheme_density.py): scheme -> dim -> h/dx = 1, 1.5, 2, 3
LATTICE_TABLE = {
    "sph": {1: (1.0000, 1.0041, 1.0000, 1.0000), 2: (1.0009, 1.0034, 1.0000, 1.0000),
            3: (1.0000, 1.0018, 1.0001, 1.0000)},
    "gasper": {1: (1.0000, 1.0000, 1.0000, 1.0000), 2: (1.0000, 1.0000, 1.0000, 1.0000),
               3: (1.0001, 1.0000, 1.0000, 1.0000)},
    "volume": {1: (0.9523, 0.9862, 0.9942, 0.9983), 2: (0.8743, 0.9365, 0.9582, 0.9751),
               3: (0.8269, 0.9042, 0.9347, 0.9604)},
    "gasper_paper": {1: (0.4359, 0.6239, 0.7179, 0.8119), 2: (0.3441, 0.5456, 0.6550, 0.7681),
                     3: (0.2894, 0.4930, 0.6110, 0.7365)},
}
RATIOS = (1.0, 1.5, 2.0, 3.0)
#: the adaptive-h schemes (cubic spline, h from rho h^d = m eta^d)
ADAPTIVE_SCHEMES = ("asph", "asph_gradh")
#: what "auto" resolves to under each scheme on these lattices (cutoff 4, global step)
RESOLVED_SELF_TERM = {"gasper": "shepard"}


def lattice_sum(scheme, dim, ratio, cutoff=4.0):
    """rho / rho_true of a unit-density perfect lattice, written out from eq. 7 and 8 and
    the volume self term's equation, with no psph code: sum over lattice offsets.
    ``scheme`` "volume" is GASPHER with the volume self term; "gasper" (the Shepard
    density) reads, on a lattice where every volume is the same, the cubic spline's
    density at 2 h."""
    dx, h = 1.0, ratio
    if scheme in ADAPTIVE_SCHEMES:
        # h from rho h^d = m eta^d (eta = 1.2, m = dx^d = 1); the ratio is only the guess
        h = brentq(lambda x: lattice_sum("sph", dim, x) * x**dim - 1.2**dim, 0.8, 2.0,
                   xtol=1e-15, rtol=1e-14)
        return lattice_sum("sph", dim, h)
    if scheme == "gasper":
        return lattice_sum("sph", dim, 2.0 * ratio)
    support = 2.0 if scheme == "sph" else cutoff
    k = int(support * ratio) + 1
    axes = np.meshgrid(*[np.arange(-k, k + 1)] * dim, indexing="ij")
    r = np.sqrt(sum(a.astype(float) ** 2 for a in axes)).ravel() * dx
    r = r[(r > 0) & (r < support * h)]
    q = r / h
    if scheme == "sph":
        sigma = {1: 2 / 3, 2: 10 / (7 * math.pi), 3: 1 / math.pi}[dim] / h**dim
        w = sigma * np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2 - q) ** 3)
        return dx**dim * (w.sum() + sigma)
    c = {1: 1 / math.sqrt(math.pi), 2: 1 / math.pi**1.5, 3: 1 / (2 * math.pi**1.5)}[dim] / h
    others = dx**dim * np.sum(c * np.exp(-q * q) / r ** (dim - 1))
    if scheme == "gasper_paper":
        return others
    ball = {1: 2.0, 2: math.pi, 3: 4 * math.pi / 3}[dim]
    return brentq(lambda rho: rho * erfc((dx**dim / (rho * ball)) ** (1 / dim) / h) - others,
                  others, 10 * others, xtol=1e-15, rtol=1e-14)


def lattice_scene(scheme, dim, ratio, **kernel):
    support = 2.0 if scheme in ("sph",) + ADAPTIVE_SCHEMES else 4.0
    n = max({1: 32, 2: 12, 3: 8}[dim], int(np.ceil(2 * support * ratio)) + 2)
    return resolve({
        "scene": {"name": "lattice", "dimension": dim, "end_time": 1.0},
        "kernel": {"scheme": scheme, "h": ratio / n, **kernel},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n, "rho": 1.0},
    })


@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_a_scheme_sets_kernel_type_self_term_and_normalisation(scheme):
    # given a scene that names a scheme and none of the keys it sets
    scene = lattice_scene(scheme, 2, 1.5)
    # then the resolved kernel has the scheme's values
    expect = SCHEMES[scheme] | ({"self_term": RESOLVED_SELF_TERM[scheme]}
                                if scheme in RESOLVED_SELF_TERM else {})
    assert {k: scene.kernel[k] for k in SCHEMES[scheme]} == expect
    # and the resolved scene (scene.toml, snapshots, checkpoints) records the scheme
    # and its values, and reads back to the same scene
    again = resolve(tomllib.loads(scene.to_toml()))
    assert again.kernel.to_dict() == scene.kernel.to_dict() and again.kernel.scheme == scheme


def test_no_scheme_gets_the_shepard_gasper():
    # given the shipped Sod scene, which names no scheme and leaves self_term to "auto"
    scene = load_scene(SOD)
    # then the kernel is GASPHER with unit 1D normalisation and the Shepard density: the
    # pair sum without j = i, divided by the neighbours' volumes (docs/method.md)
    assert scene.kernel.scheme == "none" and scene.kernel.self_term == "shepard"
    ph = Physics.from_scene(scene)
    assert (ph.kernel.name, ph.kernel.self_term, ph.volume_self_term, ph.shepard) == \
        ("gasper", False, False, True)
    assert ph.kernel.norm == 1 / math.sqrt(math.pi)


@pytest.mark.parametrize("sets,expect", [
    (["kernel.scheme=sph", "kernel.type=gaussian"], ("gaussian", "include", "unit")),
    (["kernel.scheme=gasper", "kernel.self_term=exclude"], ("gasper", "exclude", "unit")),
    (["kernel.scheme=gasper_paper", "kernel.normalisation=unit"], ("gasper", "exclude", "unit")),
    # a scheme given later (a preset, --set) replaces the file's type = "gasper" ...
    (["kernel.scheme=sph"], ("cubic", "include", "unit")),
    # ... and a key given after the scheme overrides it again
    (["kernel.type=quintic", "kernel.scheme=sph"], ("cubic", "include", "unit")),
    (["kernel.scheme=sph", "kernel.type=quintic"], ("quintic", "include", "unit")),
])
def test_explicit_keys_override_the_scheme(sets, expect):
    k = load_scene(SOD, overrides=sets).kernel
    assert (k.type, k.self_term, k.normalisation) == expect


@pytest.mark.parametrize("sets,fragment", [
    (["kernel.scheme=sph", "kernel.type=gasper"],
     "scheme = 'sph' and type = 'gasper' contradict"),
    (["kernel.scheme=sph", "kernel.self_term=volume"],
     "scheme = 'sph' and self_term = 'volume' contradict"),
    (["kernel.scheme=gasper", "kernel.type=cubic"],
     "scheme = 'gasper' and type = 'cubic' contradict"),
    (["kernel.scheme=gasper_paper", "kernel.self_term=volume"],
     "scheme = 'gasper_paper' and self_term = 'volume' contradict"),
])
def test_contradictory_combinations_are_refused_in_one_line(capsys, sets, fragment):
    argv = ["run", SOD] + [a for s in sets for a in ("--set", s)] + ["--out", "/nonexistent/x"]
    rc = main(argv)
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("psph: error")]
    # then psph exits with 2 and one line names both keys and the fix
    assert rc == 2 and len(lines) == 1
    assert fragment in lines[0] and "use scheme = " in lines[0]


def test_gasper_paper_runs_the_unit_forms_dynamics():
    # given Sod A with the paper's self term in unit normalisation and as gasper_paper
    # (eq. 8 printed)
    today = Simulation(load_scene(SOD, "quick", ["kernel.self_term=exclude"]))
    paper = Simulation(load_scene(SOD, "quick", ["kernel.scheme=gasper_paper"]))
    # then the printed form reports twice the density and the same accelerations
    # and du/dt (docs/method.md: the factor 2 cancels)
    assert kernel_weight(paper.scene) == 2.0 and kernel_weight(today.scene) == 1.0
    np.testing.assert_allclose(paper.store["density"], 2 * today.store["density"], rtol=1e-14)
    scale = np.abs(today.store["acceleration"]).max()
    assert np.abs(paper.store["acceleration"] - today.store["acceleration"]).max() < 1e-13 * scale
    np.testing.assert_allclose(paper.store["du_dt"], today.store["du_dt"], rtol=1e-12,
                               atol=1e-14 * np.abs(today.store["du_dt"]).max())


@pytest.mark.parametrize("scheme", sorted(SCHEMES))
@pytest.mark.parametrize("dim,ratio", [(1, 1.0), (1, 3.0), (2, 1.5), (3, 2.0)])
def test_lattice_density_of_each_scheme_equals_the_written_out_sum(scheme, dim, ratio):
    # given a perfect periodic lattice of unit density, when the scheme sums its density
    scene = lattice_scene(scheme, dim, ratio)
    rho = Simulation(scene).store["density"] / kernel_weight(scene)
    # then every particle reads the lattice sum written out from the equations, to 2e-8:
    # lattice points exactly on the truncation radius l h (r = 6 dx at h = 1.5 dx) are in
    # or out by round-off, and each weighs about exp(-l^2) = 1e-7 of a neighbour at r ~ h
    expect = lattice_sum(scheme, dim, ratio)
    assert np.max(np.abs(rho - expect)) < 2e-8 * expect


def test_documented_lattice_table_is_the_lattice_sum():
    # docs/method.md's table, each entry to its last printed digit
    for scheme, rows in LATTICE_TABLE.items():
        for dim, row in rows.items():
            for ratio, printed in zip(RATIOS, row):
                assert abs(lattice_sum(scheme, dim, ratio) - printed) <= 5.01e-5, \
                    (scheme, dim, ratio)


def test_where_the_gasper_self_terms_read_a_uniform_gas_within_one_percent():
    # the volume self term: within 1 % only in 1D from h = 2 dx; within 5 % in 1D
    # at every h, in 2D from h = 2 dx, in 3D from h = 3 dx (docs/method.md)
    within_1 = {(d, r) for d in (1, 2, 3) for r in RATIOS
                if abs(lattice_sum("volume", d, r) - 1) < 0.01}
    within_5 = {(d, r) for d in (1, 2, 3) for r in RATIOS
                if abs(lattice_sum("volume", d, r) - 1) < 0.05}
    assert within_1 == {(1, 2.0), (1, 3.0)}
    assert within_5 == {(1, 1.0), (1, 1.5), (1, 2.0), (1, 3.0), (2, 2.0), (2, 3.0), (3, 3.0)}
    # the gasper scheme's Shepard density: within 1 % everywhere (within 1e-4)
    assert all(abs(lattice_sum("gasper", d, r) - 1) < 1e-4 for d in (1, 2, 3) for r in RATIOS)


def test_quantiles_are_the_nearest_rank_order_statistics():
    rng = np.random.default_rng(3)
    values = np.concatenate((rng.uniform(0.2, 1.8, 5001), [7.0]))
    domain = SerialDomain(np.zeros(3), np.ones(3), [False] * 3, 1)
    got = quantiles(values, (0.05, 0.5, 0.95), values.size, domain)
    s = np.sort(values)
    for q, g in zip((0.05, 0.5, 0.95), got):
        assert abs(g - s[math.ceil(q * values.size) - 1]) < 1.3e-9


def run_start(tmp_path, *sets):
    scene = load_scene(SOD, "quick", sets)
    err = io.StringIO()
    summary = run_scene(scene, str(tmp_path), steps=0, progress=False, stream=err)
    return err.getvalue(), summary


def test_paper_form_sod_warns_at_start_and_in_its_summary(tmp_path):
    # given Sod A with the paper's GASPHER form (self term excluded), h = dx
    err, summary = run_start(tmp_path, "kernel.self_term=exclude")
    warnings = [x for x in err.splitlines() if x.startswith("psph: warning")]
    # then one warning line names the median, the worst ratio, the kernel and the fix
    assert len(warnings) == 1
    w = warnings[0]
    assert "kernel gasper, self_term 'exclude'" in w and "worst" in w
    assert "use kernel.scheme = 'gasper' (the Shepard density) or kernel.self_term = " \
        "'shepard'" in w
    # and its median is the lattice sum sum_{k != 0} exp(-k^2) / sqrt(pi), |k| < 4, to the
    # printed 4 decimals (the check itself is within 1.3e-9 of the order statistic)
    median = float(w.split("density is ")[1].split()[0])
    expect = 2 / math.sqrt(math.pi) * sum(math.exp(-k * k) for k in (1, 2, 3))
    assert abs(median - expect) <= 5.1e-5, (median, expect)
    # and the summary and the run directory say the same
    assert "more than 5% off" in summary.density and summary.density in summary.text()
    assert (tmp_path / "density_check.txt").read_text().strip() == summary.density


@pytest.mark.parametrize("sets", [("kernel.scheme=sph",), ()])
def test_cubic_and_shipped_gasper_sod_do_not_warn(tmp_path, sets):
    # the cubic spline and the shipped GASPHER (the Shepard density: the cubic's at 2 h)
    err, summary = run_start(tmp_path, *sets)
    assert "warning" not in err
    assert "median 1.0000" in summary.density and "within 5%" in summary.density


def test_check_skips_the_walls_and_sees_the_diaphragm_only_in_its_tails(tmp_path):
    # given Sod A with the cubic spline: the diaphragm smooths a few particles' density
    sim = Simulation(load_scene(SOD, "quick", ["kernel.scheme=sph"]))
    check = initial_density_check(sim)
    # then the 10 wall particles are left out and the band is the lattice's 1
    assert check.n == 491
    assert abs(check.p5 - 1) < 1e-4 and abs(check.p95 - 1) < 1e-4 and not check.off


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
def test_check_is_the_same_on_two_ranks_and_warns_once(tmp_path):
    # given the quick 3D tube (h = 1.4 dx) with the volume self term, on 1 and 2 ranks
    root = os.path.dirname(JOBS)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    lines, errs = [], []
    for nranks in (1, 2):
        out = tmp_path / f"p{nranks}"
        cmd = [sys.executable, "-m", "psph.cli", "run", os.path.join(JOBS, "sod_3d.toml"),
               "--preset", "quick", "--set", "kernel.scheme=gasper", "--steps", "0",
               "--quiet", "--out", str(out)]
        if nranks > 1:
            cmd = [shutil.which("mpirun"), "-n", "2", "--oversubscribe"] + cmd
        done = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        lines.append((out / "density_check.txt").read_text())
        errs.append(done.stderr)
    # then the recorded line is the same, character for character: 0.8944 of the density
    # (the volume self term in 3D at h = 1.4 dx, docs/method.md)
    assert lines[0] == lines[1] and "median 0.8944" in lines[0]
    # and rank 0 alone warned
    assert [e.count("psph: warning: the initial summation density") for e in errs] == [1, 1]


def test_a_resumed_run_repeats_the_check_of_its_start(tmp_path):
    from psph.run import resume_run

    _, first = run_start(tmp_path, "kernel.scheme=gasper", "kernel.self_term=volume",
                         "checkpoint.every_steps=1")
    resumed = resume_run(str(tmp_path), steps=2, progress=False, stream=io.StringIO())
    assert resumed.density == first.density and "median 0.9523" in resumed.density
