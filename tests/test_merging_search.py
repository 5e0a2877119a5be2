"""The merging candidates' search (psph.physics.merging.close_pairs): every pair closer
than the merging reach, on any arrangement, so that the pairs that merge are those of
a brute-force search, bit for bit."""
import numpy as np
import pytest

from psph.physics.merging import close_pairs, mutual_pairs


def brute_pairs(pos, reach):
    d = pos[:, None, :] - pos[None, :, :]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    i, j = np.nonzero(np.triu(r2 < reach * reach, 1))
    return set(zip(i.tolist(), j.tolist()))


def sets(rng):
    """Clustered 3D points, a 2D lattice (shared coordinates) with close pairs, a 1D
    line, coincident points, and a far outlier (the k-d tree fallback)."""
    reach = 0.01
    centres = rng.uniform(0, 1, (40, 3))
    clustered = (centres[rng.integers(0, 40, 600)] + rng.normal(0, 0.01, (600, 3)))
    g = np.arange(20) * 0.02
    lattice = np.zeros((400, 3))
    lattice[:, 0], lattice[:, 1] = [a.ravel() for a in np.meshgrid(g, g)]
    lattice[::7, 0] += 0.0115                # pairs 0.0085 apart, inside the reach ...
    lattice[3::11, 1] += 0.0099              # ... and 0.0101 apart, just outside
    line = np.zeros((300, 3))
    line[:, 0] = np.sort(rng.uniform(0, 1, 300))
    coincident = np.repeat(rng.uniform(0, 1, (50, 3)), 3, axis=0)
    outlier = np.vstack((clustered[:200], [[1e17, -3e16, 5e16]]))
    return [("clustered", clustered, reach), ("lattice", lattice, reach),
            ("line", line, reach), ("coincident", coincident, reach),
            ("outlier", outlier, reach)]


@pytest.mark.parametrize("case", range(5))
def test_close_pairs_holds_every_pair_within_the_reach(case):
    name, pos, reach = sets(np.random.default_rng(7))[case]
    got = close_pairs(pos, reach)
    assert np.all(got[:, 0] < got[:, 1]), name
    assert len({tuple(p) for p in got.tolist()}) == len(got), name   # no pair twice
    d = pos[got[:, 0]] - pos[got[:, 1]]
    within = np.einsum("ij,ij->i", d, d) < reach * reach
    assert {tuple(p) for p in got[within].tolist()} == brute_pairs(pos, reach), name
    # the superset reaches at most 1e-6 beyond the reach
    assert np.all(np.sqrt(np.einsum("ij,ij->i", d, d)) <= reach * (1 + 2e-6)), name


def test_the_merging_pairs_are_those_of_a_brute_force_search():
    rng = np.random.default_rng(3)
    for name, pos, reach in sets(rng):
        n = len(pos)
        h = rng.uniform(0.08, 0.1, n)
        ids = rng.permutation(n).astype(np.int64) + 100
        fixed = rng.uniform(size=n) < 0.05
        got = mutual_pairs(pos, h, ids, fixed, 0.1, 3)
        # brute force: each particle's nearest (ties: lower id) within 0.1 max(h_a, h_b)
        d = pos[:, None, :] - pos[None, :, :]
        r2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
        lim = 0.1 * np.maximum(h[:, None], h[None, :])
        ok = (r2 < lim * lim) & ~fixed[:, None] & ~fixed[None, :]
        np.fill_diagonal(ok, False)
        best = np.full(n, -1)
        for a in range(n):
            cand = np.flatnonzero(ok[a])
            if cand.size:
                best[a] = cand[np.lexsort((ids[cand], r2[a, cand]))[0]]
        want = {(a, b) for a, b in enumerate(best)
                if b >= 0 and best[b] == a and ids[a] < ids[b]}
        assert {tuple(p) for p in got.tolist()} == want, name
        assert len(want) > 0 or name in ("line", "outlier"), name
