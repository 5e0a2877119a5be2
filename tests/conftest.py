"""Suite-wide pytest hooks."""
import os

import pytest


def pytest_collection_modifyitems(session, config, items):
    """Long runs (marked ``slow``) first, the rest after, each group in collection order.

    jobs/test.sh runs the suite on two pytest-xdist workers: a long run that starts
    last leaves the other worker idle until it ends, while long runs started first
    are shared out and the short tests fill the gaps (longest first).  Without
    xdist the order changes nothing but the order of the report.  Tests that share
    a fixture wider than one test are grouped onto one worker (below).
    """
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
    for item in items:
        shared = _shared_fixtures(item)
        if shared:
            item.add_marker(pytest.mark.xdist_group("+".join(shared)))


def _shared_fixtures(item):
    """The fixtures wider than one test (module, class, session) that a test file defines.

    jobs/test.sh deals tests out with ``--dist loadgroup``: tests marked with one
    ``xdist_group`` go to one worker.  Without it two workers would each set up the
    same module fixture: the three 2001-particle Sod runs of tests/test_sod.py ran
    twice (about 20 s of CPU).  Fixtures of plugins and of the root conftest (no
    base id) are left out: tmp_path_factory is session-wide and cheap.
    """
    info = getattr(item, "_fixtureinfo", None)
    names = []
    for name in item.fixturenames:
        defs = info.name2fixturedefs.get(name) if info is not None else None
        if defs and defs[-1].scope != "function" and defs[-1].baseid:
            names.append(f"{defs[-1].baseid}::{name}")
    return sorted(names)


def pytest_configure(config):
    """MPI ranks that wait yield their core (Open MPI's ``mpi_yield_when_idle``).

    Open MPI turns this on by itself only when a job has more ranks than the machine
    has cores.  The suite runs its 2-rank jobs beside the other xdist worker's tests,
    so a rank that spun at full speed in a collective call would take the core its
    partner needs; measured on the quick viscous disc, 200 steps on 2 ranks under
    load: 16 s of CPU spinning, 8 s yielding (wall 56 s and 36 s).  Set here, every
    mpirun that a test starts inherits it; the results are the same to the bit.
    """
    os.environ.setdefault("OMPI_MCA_mpi_yield_when_idle", "1")


@pytest.fixture
def with_and_without_kept_rows(monkeypatch):
    """run(make_simulation, steps) -> (store with the density pass's rows kept for the
    later passes, store with nothing kept): the same steps of two fresh simulations
    (the bitwise density pass's or the fast mode's, whichever runs)."""
    import psph.simulation as sim_module

    kept_any = []

    def spy(keep):
        def spied(*args):
            out = keep(*args)
            kept_any.append(len(out[2]) > 0)
            return out
        return spied

    for name in ("density_sum_keep", "density_pairs_once"):
        monkeypatch.setattr(sim_module, name, spy(getattr(sim_module, name)))

    def run(make_simulation, steps):
        stores = []
        for rows in (sim_module.KEEP_ROWS, 0):
            monkeypatch.setattr(sim_module, "KEEP_ROWS", rows)
            kept_any.clear()
            sim = make_simulation()
            for _ in range(steps):
                sim.step()
            stores.append(sim.store)
            # the first run did keep rows (else it would compare two plain runs)
            assert any(kept_any) == (rows > 0)
        return stores

    return run
