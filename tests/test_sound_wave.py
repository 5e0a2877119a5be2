"""Linear sound speed on a lattice for each kernel (the dispersion error behind the Sod errors)."""
import pytest

from psph.analysis.waves import linear_wave_speed


@pytest.mark.parametrize("ratio", (1.2, 2.0, 3.0))
def test_gaussian_carries_sound_at_the_right_speed(ratio):
    assert abs(linear_wave_speed("gaussian", ratio) - 1.0) < 0.01


def test_cubic_spline_sound_speed_dips_near_h_of_one_and_a_half_spacings():
    # measured 1.000, 1.031, 0.866, 0.999 at h/dx = 1, 1.2, 1.5, 2: the dip at 1.5
    # is what a constant-h rarefaction crosses (docs/accuracy.md)
    assert abs(linear_wave_speed("cubic", 2.0) - 1.0) < 0.005
    assert linear_wave_speed("cubic", 1.5) < 0.9


@pytest.mark.parametrize("ratio", (1.0, 2.0))
def test_paper_gasper_runs_fast_and_the_volume_self_term_fixes_it(ratio):
    # self term excluded: density too low, p/rho^2 too high -> c_eff 1.34 (h = dx), 1.14 (2 dx)
    assert linear_wave_speed("gasper", ratio, self_term="exclude") > 1.1
    assert abs(linear_wave_speed("gasper", ratio, self_term="volume") - 1.0) < 0.01


@pytest.mark.parametrize("ratio, bound", [(1.0, 0.025), (2.0, 0.01)])
def test_the_shepard_gasper_wave_speed(ratio, bound):
    # the Shepard density (the default): c_eff / c = 1.0196 at h = dx, 1.0072 at 2 dx
    # (measured; docs/method.md): the lattice density is right, but the energy equation
    # integrates the raw pair sum's rate, not the Shepard density's (docs/method.md)
    assert abs(linear_wave_speed("gasper", ratio) - 1.0) < bound
