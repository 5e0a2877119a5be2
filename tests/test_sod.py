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


#: the kernels of the paper-layout runs: the kernel's own density, and GASPHER twice, with
#: its default Shepard density and as the paper prints it (j != i, unit normalisation)
SOD_KERNELS = {"cubic": ("kernel.type=cubic",), "gaussian": ("kernel.type=gaussian",),
               "gasper": ("kernel.type=gasper",),
               "gasper_paper": ("kernel.type=gasper", "kernel.self_term=exclude")}


@pytest.fixture(scope="module", params=list(SOD_KERNELS))
def sod_run(request, tmp_path_factory):
    # the paper's layout (2001 particles, h = 0.05) for every kernel
    return request.param, *run(tmp_path_factory, "sod_a", *SOD_KERNELS[request.param])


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
    # and every particle of the tube keeps or gains entropy to within 0.5 % (the smoothed
    # density jump at the diaphragm starts slightly off the initial states).  Not so with
    # the Shepard density: its du/dt is the raw pair sum's rate, not the Shepard density's,
    # so particles lose entropy where the neighbours' volumes change fast: measured 0.940
    # (the particle that started at the diaphragm, x = 49.9, now at the contact) and 0.970
    # (in the shock front); docs/method.md
    moving = ~last["fixed"]
    assert np.min(a1[moving] / a0[moving]) > (0.93 if kernel == "gasper" else 0.995), kernel


# L1 density error at the paper's layout (2001 particles, h = dx, t = 23), measured
# (docs/accuracy.md): cubic 0.1111, Gaussian 0.0659 (both under-resolved: the shock 36 h
# and 16 h behind), GASPHER in the paper's form 5.47 (unit normalisation with the self
# term excluded: at h = dx the self term it drops is most of the density), GASPHER with
# its default Shepard density 0.0575. The bounds are the figures x 1.2: deterministic runs,
# so a regression that makes any of them worse fails.
PAPER_LAYOUT_L1 = {"cubic": 0.133, "gaussian": 0.079, "gasper": 0.069, "gasper_paper": 6.6}


def test_l1_error_at_the_papers_layout_is_the_measured_one(sod_run):
    kernel, summary, first, last, stats = sod_run
    err = l1_errors(last)["density"]
    assert err <= PAPER_LAYOUT_L1[kernel], (kernel, err)
    # and none is mistaken for a resolved run (h = 2 dx: 0.014, 0.002, 0.017)
    assert err > 0.05, (kernel, err)


def test_gasper_with_the_volume_self_term_meets_a_bound_at_two_spacings(tmp_path_factory):
    # given GASPHER with its self-consistent self term at h = 2 dx, 501 particles (the
    # 2001-particle figure is 0.0166, docs/accuracy.md; this one costs a second)
    summary, first, last, stats = run(tmp_path_factory, "sod_a", "kernel.type=gasper",
                                      "kernel.self_term=volume", "setup.n_particles=501",
                                      "kernel.h=0.4")
    sol = exact_for_snapshot(last)
    from psph.analysis.shocktube import measured_shock_position
    # then measured: L1 0.0195, the shock +0.09 h, energy error 1.5e-6; bounds 1.5x (L1)
    # and 1 h (the shock)
    assert l1_errors(last)["density"] <= 0.03
    assert abs(measured_shock_position(last, sol) - sol.shock_position(last.time)) <= 0.4
    assert max(abs(x) for x in stats["energy_error"]) < 1e-5


def l1_density(tmp_path_factory, scene, kernel, preset):
    summary, first, last, stats = run(tmp_path_factory, scene, f"kernel.type={kernel}",
                                      preset=preset)
    assert np.all(np.isfinite(last["density"])) and np.all(np.isfinite(last["velocity"]))
    return l1_errors(last)["density"], last


# Acceptance bounds of the serial-core issue: L1 <= 5e-3 at 2001 particles and
# <= 2.5e-3 at 4x the particles (h scaled with the spacing).  They hold at
# h = 2 dx (preset "resolved"); at the paper's h = dx no kernel meets them
# (docs/accuracy.md has the full table, benchmarks/accuracy_sod.py makes it).
@pytest.fixture(scope="module")
def gaussian_resolved_l1(tmp_path_factory):
    """scene -> L1 density error of the Gaussian at 2001 particles, h = 2 dx, run once."""
    errors = {}

    def l1(scene):
        if scene not in errors:
            errors[scene] = l1_density(tmp_path_factory, scene, "gaussian", "resolved")[0]
        return errors[scene]
    return l1


@pytest.mark.parametrize("scene", ["sod_a", "sod_b"])
def test_gaussian_sod_l1_at_2001_particles(gaussian_resolved_l1, scene):
    err = gaussian_resolved_l1(scene)
    assert err <= 5e-3, err


@pytest.mark.parametrize("scene", ["sod_a", "sod_b"])
def test_gaussian_sod_l1_at_least_halves_with_four_times_the_particles(
        tmp_path_factory, gaussian_resolved_l1, scene):
    # the headline of the 4x bound below (5e-3 at 2001 particles, 2.5e-3 at 8001: four
    # times the particles at h = 2 dx halve the error) one size down, 501 -> 2001
    # particles, in a second instead of a minute per scene.  Measured: L1 0.00761 ->
    # 0.00196 (sod_a) and 0.00851 -> 0.00217 (sod_b), factors 3.9; at 8001 particles
    # 4.87e-4 and 5.43e-4 (factors 4.0).  The bound is the acceptance's factor, 2.
    _, _, last, _ = run(tmp_path_factory, scene, "kernel.type=gaussian",
                        "setup.n_particles=501", "kernel.h=0.4")
    coarse = l1_errors(last)["density"]
    assert gaussian_resolved_l1(scene) <= coarse / 2.0, (coarse, gaussian_resolved_l1(scene))


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("PSPH_ACCEPTANCE") != "1",
                    reason="8001 particles, about a minute of CPU per scene: set "
                           "PSPH_ACCEPTANCE=1 (the quick test above checks the factor)")
@pytest.mark.parametrize("scene", ["sod_a", "sod_b"])
def test_gaussian_sod_l1_at_four_times_the_particles(tmp_path_factory, scene):
    err, _ = l1_density(tmp_path_factory, scene, "gaussian", "resolved_fine")
    assert err <= 2.5e-3, err


# Blast wave (p1/p2 = 1e4, t = 42, 2001 particles, h = 2 dx), measured L1 density error
# (docs/accuracy.md): cubic 0.01643, Gaussian 0.00569. The runs are deterministic; the
# bounds leave 1.5x for other machines' rounding and numba versions, and still fail a
# regression as large as the cubic spline's h = dx error (0.25) or a Gaussian one that
# turns it into the cubic's.
BLAST_L1 = {"cubic": 0.025, "gaussian": 0.0085}


@pytest.mark.parametrize("kernel", ["cubic", "gaussian"])
def test_blast_wave_runs_to_the_end_and_places_the_shock_within_2h(tmp_path_factory, kernel):
    from psph.analysis.shocktube import measured_shock_position

    err, last = l1_density(tmp_path_factory, "blast", kernel, "resolved")
    sol = exact_for_snapshot(last)
    assert last.time == pytest.approx(last.scene["scene"]["end_time"], rel=1e-12)
    offset = measured_shock_position(last, sol) - sol.shock_position(last.time)
    assert abs(offset) <= 2 * last.scene["kernel"]["h"], offset
    assert err <= BLAST_L1[kernel], (kernel, err)


def test_pressure_multiplied_viscosity_in_a_shock_tube(tmp_path_factory):
    # given Sod A with 501 particles, Gaussian h = 2 dx, and the paper's pressure-multiplied
    # artificial viscosity (eq. A13) instead of Monaghan's
    sets = ["setup.n_particles=501", "kernel.type=gaussian", "kernel.h=0.4"]
    _, _, last, _ = run(tmp_path_factory, "sod_a", *sets,
                        "physics.artificial_viscosity=pressure_multiplied")
    _, _, mon, _ = run(tmp_path_factory, "sod_a", *sets)
    err, err_mon = l1_errors(last), l1_errors(mon)
    # then it captures the shock: measured L1 density 0.00813, velocity 0.0212, the shock
    # 0.13 h behind (Monaghan: 0.00761, 0.0195, 0.16 h); bounds 1.5x the figures
    assert err["density"] <= 0.012 and err["velocity"] <= 0.032, err
    from psph.analysis.shocktube import measured_shock_position
    sol = exact_for_snapshot(last)
    assert abs(measured_shock_position(last, sol) - sol.shock_position(last.time)) <= 0.4
    # and the option is the one that ran: its error is not Monaghan's (5e-4 apart)
    assert abs(err["density"] - err_mon["density"]) > 2e-4


def test_compare_writes_a_png_and_reports_the_errors(tmp_path_factory):
    summary, first, last, stats = run(tmp_path_factory, "sod_b", "kernel.type=gaussian",
                                      preset="quick")
    text, errors = compare_snapshot(last.path)
    with open(errors["png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert "density" in text and errors["density"] < 0.2
