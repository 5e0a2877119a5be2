#!/usr/bin/env bash
#SBATCH --job-name=psph-disc
#SBATCH --ntasks=64
#SBATCH --time=24:00:00
#SBATCH --signal=B:USR1@600
#SBATCH --output=psph-disc-%j.out
#SBATCH --open-mode=append
# A long psph run as a chain of SLURM jobs (docs/cluster.md).  Each job resumes the
# run from its newest valid checkpoint; 10 minutes before the wall time SLURM sends
# SIGUSR1 to this script (--signal=B:USR1@600), which passes it on to the psph ranks:
# they write a checkpoint and exit 0, and the script submits the next job.  It stops
# when the run is finished, and after a failure (no resubmission loop on a crash).  A
# restart (output but no complete checkpoint) first moves the earlier outputs into
# RUN_DIR/previous-<date>/: nothing is deleted (jobs/resume_decision.sh).
#
#   sbatch jobs/run_disc_slurm.sh                           # jobs/disc_viscous.toml
#   sbatch --export=ALL,SCENE=jobs/disc.toml jobs/run_disc_slurm.sh
#
# Variables: SCENE (default jobs/disc_viscous.toml, the paper's viscous disc), PRESET,
# RUN_DIR (runs/<scene file name>), LAUNCH (default "srun"; "mpirun" works too),
# PSPH (default "psph"), PSPH_ARGS, RUN_ARGS (the first segment's `psph run` only,
# e.g. "--set time.block_steps=true"), PROGRESS_EVERY (seconds between progress lines
# in the job's log, default 60; 0 for none), MODULES (module names to load, e.g. "openmpi hdf5"),
# JOB_SCRIPT (what to resubmit; default jobs/run_disc_slurm.sh, since under SLURM $0 is
# a spooled copy).
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
SCENE=${SCENE:-jobs/disc_viscous.toml}
PRESET=${PRESET:-}
RUN_DIR=${RUN_DIR:-runs/$(basename "$SCENE" .toml)${PRESET:+_$PRESET}}
LAUNCH=${LAUNCH:-srun}
PSPH=${PSPH:-psph}
JOB_SCRIPT=${JOB_SCRIPT:-jobs/run_disc_slurm.sh}
if [ -n "${MODULES:-}" ]; then
  # shellcheck disable=SC2086
  module load $MODULES
fi
source jobs/resume_decision.sh

action=$(psph_next_action "$RUN_DIR")
echo "[psph job ${SLURM_JOB_ID:-?}] $action ($RUN_DIR)"
[ "$action" = done ] && exit 0
psph_command "$action" "$SCENE" "$RUN_DIR"

# the job step runs in the background so that this shell can take SIGUSR1 and pass it on
# shellcheck disable=SC2086
$LAUNCH $PSPH "${PSPH_CMD[@]}" ${PSPH_ARGS:-} &
pid=$!
trap 'echo "[psph job] wall time nearly up: checkpoint"; kill -USR1 "$pid" 2>/dev/null || true' USR1
status=0
wait "$pid" || status=$?
if [ "$status" -gt 128 ]; then  # wait was interrupted by the trap: wait for psph itself
  status=0
  wait "$pid" || status=$?
fi
if [ "$status" -ne 0 ]; then
  echo "[psph job] psph failed with status $status: not resubmitting" >&2
  exit "$status"
fi
if [ "$(psph_next_action "$RUN_DIR")" != done ]; then
  echo "[psph job] not finished: submitting the next job"
  sbatch --dependency=afterany:"${SLURM_JOB_ID:-0}" --export=ALL "$JOB_SCRIPT"
fi
