#!/usr/bin/env bash
# The main job: set up what is missing, then run the quick cooled accretion disc
# (the paper's close binary and L1 mass transfer, locally isothermal gas, alpha_SS = 1;
# preset "quick": h = 0.02, 2 orbits) on 2 MPI ranks, print its report and draw its
# plots (docs/disc.md).  The shock tubes: bash jobs/sod.sh
#
#   bash jobs/main.sh
#
# Output: runs/disc_cooled_quick/ (snapshots, statistics.csv, scene.toml,
# checkpoints/, report.json) and runs/disc_cooled_quick/plots/*.png
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash jobs/setup.sh
if [ "$(id -u)" = 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
psph="$here/.venv/bin/psph"
out=runs/disc_cooled_quick
mpirun -n 2 --oversubscribe "$psph" run jobs/disc_cooled.toml --preset quick --out "$out" --overwrite
"$psph" report "$out" --json
"$psph" plot "$out"
