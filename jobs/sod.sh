#!/usr/bin/env bash
# The shock tubes: set up what is missing, then run the Sod shock tube (paper B1)
# with each kernel at h = 2 dx (preset "resolved", see docs/accuracy.md) and compare
# it with the exact solution (L1 errors + PNG plots).
#
#   bash jobs/sod.sh
#
# Output: runs/sod_a_<kernel>/ and runs/sod_a_gasper_volume/ (snapshots, statistics.csv, scene.toml) and
# runs/sod_a_<kernel>/snapshot_0001_compare.png
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash jobs/setup.sh
psph="$here/.venv/bin/psph"
for kernel in gasper cubic gaussian; do
  "$psph" run jobs/sod_a.toml --preset resolved --set kernel.type="$kernel" --out "runs/sod_a_$kernel" --overwrite
  "$psph" compare "runs/sod_a_$kernel/snapshot_0001.h5"
done
# GASPHER with the self-consistent self term (docs/method.md, docs/accuracy.md)
"$psph" run jobs/sod_a.toml --preset resolved --set kernel.self_term=volume --out runs/sod_a_gasper_volume --overwrite
"$psph" compare runs/sod_a_gasper_volume/snapshot_0001.h5
