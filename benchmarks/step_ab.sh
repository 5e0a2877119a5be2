#!/bin/bash
# psph bench step of two versions of the code, side by side: fresh processes,
# alternating A, B, A, B ... so that the machine's load falls on both alike.
#
#   git worktree add --detach /tmp/psph-before 220e37c
#   bash benchmarks/step_ab.sh /tmp/psph-before . [REPS] > benchmarks/results/step_ab.txt
#
# Environment: N (particles, default 97336 = 46^3), STEPS (timed steps, default 10),
# KERNELS (kernel:neighbours pairs, default "gasper:98 cubic:57", the settings of
# docs/performance.md), EXTRA (more `psph bench step` options, e.g. --fast),
# PYTHON (default: this checkout's .venv/bin/python).  Prints one line per run:
# particle updates/s, density and force pass pairs/s (thread CPU time medians).
set -euo pipefail
a=$(cd "$1" && pwd); b=$(cd "$2" && pwd); reps=${3:-3}
here=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
out=$(mktemp -d)
echo "# step_ab: A = $a ($(git -C "$a" rev-parse --short HEAD)), B = $b ($(git -C "$b" rev-parse --short HEAD)), N = ${N:-97336}, ${STEPS:-10} steps, $(date -Iseconds), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# rep kernel version updates/s density_pairs/s force_pairs/s"
for rep in $(seq "$reps"); do
  for kn in ${KERNELS:-gasper:98 cubic:57}; do
    k=${kn%:*}; nb=${kn#*:}
    for tree in "$a" "$b"; do
      tag=A; [ "$tree" = "$b" ] && tag=B
      r=$(cd "$tree" && PYTHONPATH="$tree" "$py" -m psph.cli bench step --dim 3 --n "${N:-97336}" \
            --kernel "$k" --neighbours "$nb" --steps "${STEPS:-10}" --out "$out" ${EXTRA:-} 2>&1 \
          | grep -E "updates per second|pass pairs per second" | awk '{print $(NF-1)}' | tr "\n" " ")
      echo "$rep $k $tag $r"
    done
  done
done
rm -rf "$out"
