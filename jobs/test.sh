#!/usr/bin/env bash
# Set up what is missing, then run the whole test suite: serial (two pytest-xdist
# workers), then 2-rank MPI.  CI (.ci/run) and the README's quick start call this.
#
#   bash jobs/test.sh [extra pytest arguments]
#
# PSPH_TEST_WORKERS=N sets the number of xdist workers (default 2, the CI
# machine's cores; 0 runs the serial suite in one process).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash jobs/setup.sh
py="$here/.venv/bin/python"
if [ "$(id -u)" = 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
export OMPI_MCA_rmaps_base_oversubscribe=1
workers="${PSPH_TEST_WORKERS:-2}"
pytest=("$py" -m pytest -q -p no:cacheprovider)

# A fresh clone has no Numba cache.  Compile the two big loops (density_sum and
# hydro_forces inline a copy of their loop per kernel and dimension: about 20 and
# 28 s of CPU) once each, side by side, before the workers start: otherwise
# every worker compiles both at the same time, and two processes saving one
# function's cache at once can garble its index.  A warm cache makes this ~5 s.
if [ "$workers" != 0 ]; then
  "${pytest[@]}" "tests/test_neighbours.py::test_cell_density_equals_brute_force[cubic-3-1]" &
  warm_density=$!
  "${pytest[@]}" "tests/test_neighbours.py::test_cell_forces_equal_brute_force[none-cubic-3-1]"
  wait "$warm_density"
  # loadgroup: a few tests at a time to whichever worker runs short, except that tests
  # sharing a module fixture (tests/conftest.py marks them) go together to one worker
  xdist=(-n "$workers" --dist loadgroup)
else
  xdist=()
fi

# pytest exits 5 when it collects no test: that is a failure here too (set -e);
# without pytest-xdist installed, -n is an unknown option and pytest fails (exit 4)
"${pytest[@]}" "${xdist[@]}" tests "$@"
if ls tests/mpi/test_*.py >/dev/null 2>&1; then
  mpirun -n 2 "${pytest[@]}" --with-mpi tests/mpi "$@"
fi
