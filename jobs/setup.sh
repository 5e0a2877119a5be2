#!/usr/bin/env bash
# Set up what is missing for psph, and nothing that is already there.
#
#   bash jobs/setup.sh            # OS packages, .venv/, parallel h5py, psph (editable) + test and analysis extras
#
# Steps, each skipped when already done:
#   1. Debian packages: Open MPI, parallel HDF5 (libhdf5-openmpi-dev), compilers, python3-venv
#   2. a virtual environment at .venv/ in the repository root
#   3. h5py built from source against the parallel HDF5 (docs/architecture.md section 8);
#      if that build fails, plain h5py from a wheel (serial snapshots still work)
#   4. psph installed editable with its [test] and [analysis] (yt) extras
# Set PSPH_SKIP_APT=1 to skip step 1 (e.g. on a cluster with modules, see docs/cluster.md).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
venv="$here/.venv"
log() { printf '[psph setup] %s\n' "$*"; }

# --- 1. OS packages ------------------------------------------------------
apt_pkgs=(openmpi-bin libopenmpi-dev libhdf5-openmpi-dev pkg-config build-essential python3-venv python3-dev)
if [ "${PSPH_SKIP_APT:-0}" != 1 ] && command -v apt-get >/dev/null 2>&1; then
  missing=()
  for p in "${apt_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    if [ "$(id -u)" != 0 ]; then
      log "missing OS packages: ${missing[*]} (run as root, or install them and set PSPH_SKIP_APT=1)"; exit 1
    fi
    log "installing OS packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
fi

# --- 2. virtual environment ----------------------------------------------
py="${PSPH_PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  log "creating virtual environment at .venv/"
  "$py" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
fi
vpy="$venv/bin/python"
pipq() { "$vpy" -m pip install -q --disable-pip-version-check "$@"; }

# --- 3. h5py with MPI support ---------------------------------------------
h5py_state() {
  "$vpy" - <<'PY' 2>/dev/null || echo none
import h5py
print("mpi" if h5py.get_config().mpi else "serial")
PY
}
state="$(h5py_state)"
# a failed build is not retried until this script changes (the marker holds its hash)
self_hash="$(sha256sum "$here/jobs/setup.sh" | cut -c1-16)"
failed_marker="$venv/.psph-h5py-mpi-failed"
if [ "$state" != mpi ] && [ "$(cat "$failed_marker" 2>/dev/null)" != "$self_hash" ] && command -v mpicc >/dev/null 2>&1 \
   && pkg-config --exists hdf5-openmpi 2>/dev/null; then
  log "building h5py against parallel HDF5 (about 3 minutes, cached by pip afterwards)"
  pipq --upgrade "setuptools>=77" "cython>=3" pkgconfig packaging wheel numpy mpi4py
  if CC=mpicc HDF5_MPI=ON HDF5_PKGCONFIG_NAME=hdf5-openmpi \
     "$vpy" -m pip install -q --disable-pip-version-check --no-build-isolation --no-binary=h5py --force-reinstall --no-deps h5py; then
    state="$(h5py_state)"
  else
    log "parallel h5py build failed: falling back to serial h5py (snapshots are written rank by rank)"
    echo "$self_hash" > "$failed_marker"
  fi
fi
if [ "$state" = none ]; then
  log "installing serial h5py"
  pipq h5py
  state="$(h5py_state)"
fi

# --- 4. psph itself -------------------------------------------------------
stamp="$venv/.psph-installed"
extras="test,analysis"
want="$(sha256sum pyproject.toml | cut -c1-16) $extras"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  log "installing psph (editable) with extras $extras"
  pipq -e ".[$extras]"
  echo "$want" > "$stamp"
fi
log "ready: $("$vpy" -c 'import psph, h5py, mpi4py, numba; print("psph", psph.__version__, "| h5py", h5py.__version__, "mpi" if h5py.get_config().mpi else "serial", "| numba", numba.__version__)')"
