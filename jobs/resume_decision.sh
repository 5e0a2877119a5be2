# Sourced by the batch scripts: what the next segment of a run should do.
#
#   psph_next_action RUN_DIR   ->  prints one of
#     done     RUN_DIR/finished exists: the run reached its end
#     resume   RUN_DIR/checkpoints/ holds a complete checkpoint (one with its .sha256;
#              `psph resume` itself picks the newest one that verifies)
#     restart  RUN_DIR holds output but no complete checkpoint: start again, after moving
#              the earlier outputs aside (psph_set_aside; nothing is deleted)
#     run      nothing there yet: a fresh run
psph_next_action() {
  local dir=$1
  if [ -e "$dir/finished" ]; then
    echo done
  elif compgen -G "$dir/checkpoints/checkpoint_*.h5.sha256" >/dev/null; then
    echo resume
  elif compgen -G "$dir/snapshot_*.h5" >/dev/null || [ -d "$dir/checkpoints" ]; then
    echo restart
  else
    echo run
  fi
}

# psph_set_aside RUN_DIR: move everything in RUN_DIR (but earlier previous-* directories)
# into RUN_DIR/previous-YYYYmmdd-HHMMSS/, and say so.  Fails, and moves nothing more,
# when a move fails: the batch scripts (set -e) then stop instead of starting over.
psph_set_aside() {
  local dir=$1 base dest f n=1
  base="$dir/previous-$(date +%Y%m%d-%H%M%S)"
  dest=$base
  while [ -e "$dest" ]; do  # two restarts within a second
    n=$((n + 1))
    dest="$base-$n"
  done
  mkdir "$dest" || return 1
  for f in "$dir"/* "$dir"/.[!.]*; do
    [ -e "$f" ] || continue
    case ${f##*/} in previous-*) continue ;; esac
    mv "$f" "$dest/" || return 1
  done
  echo "[psph job] restart: the earlier outputs of $dir are kept in $dest (nothing deleted)"
}

# psph_command ACTION SCENE RUN_DIR: the psph arguments for an action, in the array PSPH_CMD;
# for restart it first moves the earlier outputs aside (psph_set_aside).  RUN_ARGS (words,
# e.g. "--set time.block_steps=true") go to `psph run` only: a resumed run takes its scene
# from the checkpoint.
psph_command() {
  # a progress line every PROGRESS_EVERY seconds in the job's log (0: none)
  local progress=(--progress-every "${PROGRESS_EVERY:-60}")
  [ "${PROGRESS_EVERY:-60}" = 0 ] && progress=(--quiet)
  case $1 in
    # shellcheck disable=SC2206
    run) PSPH_CMD=(run "$2" --out "$3" "${progress[@]}" ${PRESET:+--preset "$PRESET"} ${RUN_ARGS:-}) ;;
    restart) psph_set_aside "$3" || return 1
      # shellcheck disable=SC2206
      PSPH_CMD=(run "$2" --out "$3" "${progress[@]}" ${PRESET:+--preset "$PRESET"} ${RUN_ARGS:-}) ;;
    resume) PSPH_CMD=(resume "$3" "${progress[@]}") ;;
    *) echo "psph_command: unknown action '$1'" >&2; return 1 ;;
  esac
}
