# Sourced by the batch scripts: what the next segment of a run should do.
#
#   psph_next_action RUN_DIR   ->  prints one of
#     done     RUN_DIR/finished exists: the run reached its end
#     resume   RUN_DIR/checkpoints/ holds a complete checkpoint (one with its .sha256;
#              `psph resume` itself picks the newest one that verifies)
#     restart  RUN_DIR holds output but no complete checkpoint: start again (--overwrite)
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

# psph_command ACTION SCENE RUN_DIR: the psph arguments for an action, in the array PSPH_CMD
psph_command() {
  case $1 in
    run) PSPH_CMD=(run "$2" --out "$3" --quiet) ;;
    restart) PSPH_CMD=(run "$2" --out "$3" --overwrite --quiet) ;;
    resume) PSPH_CMD=(resume "$3" --quiet) ;;
    *) echo "psph_command: unknown action '$1'" >&2; return 1 ;;
  esac
}
