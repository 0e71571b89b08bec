#!/bin/bash
# A kill -9 of one rank of fjdem run under mpirun, and the restart from the last checkpoint
# (issue 21; docs/scaling.md), against the uninterrupted single process:
#   run_kill_restart.sh FJDEM KILL_SHIM SCENE
# Two ranks checkpoint every 2000 steps (and at step 0); rank 1 is killed with SIGKILL while it puts its
# checkpoint of step 4000 in place (tests/support/kill_shim.c), so rank 0's still names step 2000.
# mpirun then stops rank 0. The restart on two ranks goes on from step 2000 and must end with
# the single process's file (tests/mpi/compare_runs.sh).
set -uo pipefail
fjdem=$1 shim=$2 scene=$3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
source "$(dirname "$0")/compare_runs.sh"
every=(--set checkpoint.interval_steps=2000)

"$fjdem" run "$scene" "${every[@]}" --output "$work/one.h5" --quiet > "$work/one.txt" || exit 1
mpirun -np 2 --oversubscribe -x LD_PRELOAD="$shim" -x FJDEM_KILL_AT_RENAME=.rank1 -x FJDEM_KILL_AT_RENAME_COUNT=3 \
  "$fjdem" run "$scene" "${every[@]}" --output "$work/ranks.h5" --quiet > "$work/killed.txt" 2>&1
code=$?
step=$(h5dump -a /run/step "$work/ranks.ckpt.h5" 2>/dev/null | awk '/\(0\)/ {print $2}')
echo "killed run: exit $code, rank 0's checkpoint of step $step, files: $(cd "$work" && ls ranks.ckpt* | tr '\n' ' ')"
[ $code = 0 ] && { echo "FAILED: the run was not killed"; exit 1; }
[ "$step" = 2000 ] || { echo "FAILED: rank 0's checkpoint should name step 2000"; exit 1; }
mpirun -np 2 --oversubscribe "$fjdem" run "$scene" "${every[@]}" --output "$work/ranks.h5" \
  --restart "$work/ranks.ckpt.h5" > "$work/restarted.txt" 2> "$work/restarted.err" || { cat "$work/restarted.err"; exit 1; }
grep -q "restarted from step *2000" "$work/restarted.txt" || { echo "FAILED: not restarted from step 2000"; exit 1; }
compare_runs "$work/one.h5" "$work/one.txt" "$work/ranks.h5" "killed at step 4000, restarted from 2000 on 2 ranks"
