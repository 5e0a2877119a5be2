#!/usr/bin/env bash
# A long psph run under mpirun, in wall-clock segments, each resuming from the newest
# valid checkpoint, until the run is finished (docs/cluster.md).
#
#   jobs/run_disc_mpirun.sh                       # jobs/disc_viscous.toml on 2 ranks
#   PRESET=quick SCENE=jobs/disc_inviscid.toml jobs/run_disc_mpirun.sh
#   SCENE=jobs/sod_a.toml NP=4 SEGMENT=11:30:00 jobs/run_disc_mpirun.sh
#
# SCENE defaults to jobs/disc_viscous.toml, the paper's viscous disc
# (section 6; PRESET=quick for the small one, PRESET=h4e-3 for section 7) (any scene file works).  Each segment runs for at most SEGMENT
# (seconds, or a `timeout` duration such as 11h30m); then mpirun gets SIGUSR1,
# which Open MPI forwards to every rank: psph writes a checkpoint and exits with
# status 0 (timeout --preserve-status passes that on), and the next segment resumes.
# A segment that fails (nonzero
# status) stops the loop: nothing is resubmitted after a crash.  A restart (output but
# no complete checkpoint) first moves the earlier outputs into RUN_DIR/previous-<date>/:
# nothing is deleted (jobs/resume_decision.sh).
#
# Variables (all optional): SCENE, PRESET (a scene preset for the first segment), RUN_DIR (default runs/<scene file name>), NP (2),
# SEGMENT (seconds, default 43200), GRACE (seconds between SIGUSR1 and SIGKILL, 600),
# MAX_SEGMENTS (100), MPIRUN ("mpirun"), MPIRUN_ARGS, PSPH ("psph"), PSPH_ARGS (extra
# arguments for `psph run` and `psph resume`, e.g. "--steps 100000"), RUN_ARGS (extra
# arguments for the first segment's `psph run` only, e.g. "--set time.block_steps=true":
# the later segments resume with the scene stored in the checkpoint), PROGRESS_EVERY
# (seconds between the progress lines in the log, default 60; 0 for none).
set -euo pipefail
SCENE=${SCENE:-jobs/disc_viscous.toml}
PRESET=${PRESET:-}
RUN_DIR=${RUN_DIR:-runs/$(basename "$SCENE" .toml)${PRESET:+_$PRESET}}
NP=${NP:-2}
SEGMENT=${SEGMENT:-43200}
GRACE=${GRACE:-600}
MAX_SEGMENTS=${MAX_SEGMENTS:-100}
MPIRUN=${MPIRUN:-mpirun}
PSPH=${PSPH:-psph}
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=jobs/resume_decision.sh
source "$here/resume_decision.sh"

for ((segment = 1; segment <= MAX_SEGMENTS; segment++)); do
  action=$(psph_next_action "$RUN_DIR")
  echo "[psph job] segment $segment: $action ($RUN_DIR)"
  [ "$action" = done ] && exit 0
  psph_command "$action" "$SCENE" "$RUN_DIR"
  # shellcheck disable=SC2086
  timeout --preserve-status --signal=USR1 --kill-after="$GRACE" "$SEGMENT" \
    $MPIRUN -n "$NP" ${MPIRUN_ARGS:-} $PSPH "${PSPH_CMD[@]}" ${PSPH_ARGS:-}
done
echo "[psph job] stopped after $MAX_SEGMENTS segments without finishing" >&2
exit 1
