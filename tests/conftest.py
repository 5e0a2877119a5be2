"""Suite-wide pytest hooks."""


def pytest_collection_modifyitems(session, config, items):
    """Long runs (marked ``slow``) first, the rest after, each group in collection order.

    jobs/test.sh runs the suite on two pytest-xdist workers: a long run that starts
    last leaves the other worker idle until it ends, while long runs started first
    are shared out and the short tests fill the gaps (longest first).  Without
    xdist the order changes nothing but the order of the report.
    """
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
