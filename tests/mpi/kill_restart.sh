#!/usr/bin/env bash
# One rank of a distributed run killed with SIGKILL after the run's checkpoint, then the run
# restarted from every rank's checkpoint: fjdem_mpi_check compares the whole run (cracks before
# the kill included) with the single process's, to the bit (issue 21, docs/scaling.md).
#   tests/mpi/kill_restart.sh MPIEXEC FJDEM_MPI_CHECK SCENE STEPS CHECKPOINT_STEP [--set key=value ...]
set -euo pipefail
mpiexec=$1 check=$2 scene=$3 steps=$4 at=$5
shift 5
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# The first run stalls after its checkpoint, so that the kill lands in the middle of the run.
"$mpiexec" -np 2 --oversubscribe "$check" "$scene" "$steps" "$@" --checkpoint-at "$at" --checkpoint "$dir/ck" \
  --stall 120 > "$dir/first.log" 2>&1 &
runner=$!
for _ in $(seq 1 1200); do
  grep -q "checkpoint at step" "$dir/first.log" 2>/dev/null && break
  sleep 0.1
done
grep -q "checkpoint at step" "$dir/first.log" || { cat "$dir/first.log"; echo "no checkpoint"; exit 1; }
kill -9 "$(cat "$dir/ck.rank1.pid")"
if wait "$runner"; then
  cat "$dir/first.log"
  echo "the run was not stopped by the kill"
  exit 1
fi
echo "rank 1 killed after the checkpoint at step $at; restarting"
"$mpiexec" -np 2 --oversubscribe "$check" "$scene" "$steps" "$@" --restart "$dir/ck"
