#!/usr/bin/env bash
# Set up what is missing, then run the whole test suite: serial, then 2-rank MPI.
#
#   bash jobs/test.sh [extra pytest arguments]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash jobs/setup.sh
py="$here/.venv/bin/python"
if [ "$(id -u)" = 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
export OMPI_MCA_rmaps_base_oversubscribe=1
# pytest exits 5 when it collects no test: that is a failure here too (set -e)
"$py" -m pytest -q -p no:cacheprovider tests "$@"
if ls tests/mpi/test_*.py >/dev/null 2>&1; then
  mpirun -n 2 "$py" -m pytest -q -p no:cacheprovider --with-mpi tests/mpi "$@"
fi
