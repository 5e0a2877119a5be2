"""The numba loops of a block substep against their plain numpy twins, bit for bit."""
import numpy as np
import pytest

from psph.boundaries.injection import occupied_injectors, occupied_injectors_hinted
from psph.integrate import kick_velocity


def kick_numpy(v, a, omega, tau):
    """K(v, a, tau) of a rotating frame in array passes (kick_velocity's scalar-tau form)."""
    b = omega * tau
    cx = v[:, 0] + tau * a[:, 0] + b * v[:, 1]
    cy = v[:, 1] + tau * a[:, 1] - b * v[:, 0]
    out = np.empty_like(v)
    inv = 1.0 / (1.0 + b * b)
    out[:, 0] = (cx + b * cy) * inv
    out[:, 1] = (cy - b * cx) * inv
    out[:, 2] = v[:, 2] + tau * a[:, 2]
    return out


@pytest.mark.parametrize("omega", [1.0, 0.37])
def test_kick_with_one_tau_per_row_equals_the_array_formula(omega):
    # given velocities, accelerations and one kick length per row (block steps)
    rng = np.random.default_rng(1)
    v, a = rng.normal(size=(5000, 3)), rng.normal(size=(5000, 3)) * 1e3
    tau = rng.normal(size=5000) * 1e-3
    # when kicked row by row, then every bit is the array formula's
    assert kick_velocity(v, a, omega, tau).tobytes() == kick_numpy(v, a, omega, tau).tobytes()


def test_occupied_injectors_equals_brute_force():
    # given injectors on a line and particles around them, some inside the radius
    rng = np.random.default_rng(2)
    inj = np.zeros((40, 3))
    inj[:, 0] = np.linspace(0.0, 1.0, 40)
    pos = rng.uniform(-0.1, 1.1, size=(300, 3)) * [1.0, 0.05, 0.05]
    radius = 0.01
    lo, hi = inj.min(axis=0) - radius, inj.max(axis=0) + radius
    # when the occupancy is searched, then it is that of all pairs
    d2 = ((pos[:, None, :] - inj[None, :, :]) ** 2).sum(axis=2)
    expect = (d2 < radius * radius).any(axis=0).astype(float)
    got = occupied_injectors(pos, inj, radius, lo, hi)
    assert 0 < expect.sum() < len(inj)
    assert np.array_equal(got, expect)


@pytest.mark.parametrize("sorted_ids", [True, False])
def test_occupant_hints_only_shorten_the_search(sorted_ids):
    # given particles near injectors, and hints that are right, stale or missing
    rng = np.random.default_rng(3)
    inj = np.zeros((40, 3))
    inj[:, 0] = np.linspace(0.0, 1.0, 40)
    radius = 0.01
    lo, hi = inj.min(axis=0) - radius, inj.max(axis=0) + radius
    ids = np.arange(300) * 3 if sorted_ids else rng.permutation(300) * 3
    hint = np.full(40, -1, dtype=np.int64)
    for step in range(4):
        pos = rng.uniform(-0.1, 1.1, size=(300, 3)) * [1.0, 0.05, 0.05]
        hint[::7] = rng.integers(-1, 900, size=hint[::7].size)   # stale and unknown ids
        # when searched with the hints, then the occupancy is that without them
        got = occupied_injectors_hinted(pos, ids, inj, radius, lo, hi, hint)
        assert np.array_equal(got, occupied_injectors(pos, inj, radius, lo, hi))
        # and each occupied injector's hint names a particle within the radius
        for k in np.flatnonzero(got):
            if hint[k] >= 0:
                p = int(np.flatnonzero(ids == hint[k])[0])
                assert np.sum((pos[p] - inj[k]) ** 2) < radius * radius
