"""Domain decomposition: ORB boxes, ghost (halo) exchange and migration.

Every function takes the communicator as its first argument (an mpi4py
communicator, or None for a serial run); nothing here grabs COMM_WORLD.
:class:`MPIDomain` (``psph.decomposition.domain``), the domain the step loop
talks to under ``mpirun``, is imported on first use only, so a serial run
never initialises MPI.
"""

from .ghosts import GhostPlan, exchange_arrays, ghost_candidates, ghost_exchange_plan, migrate
from .orb import OrbTree, load_imbalance, orb_decompose

__all__ = [
    "OrbTree",
    "orb_decompose",
    "load_imbalance",
    "GhostPlan",
    "ghost_candidates",
    "ghost_exchange_plan",
    "exchange_arrays",
    "migrate",
    "MPIDomain",
]


def __getattr__(name):
    if name == "MPIDomain":
        from .domain import MPIDomain
        return MPIDomain
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
