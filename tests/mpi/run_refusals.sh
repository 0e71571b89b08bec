#!/bin/bash
# fjdem under mpirun refuses, before any step and with exit code 2, what a run over several
# processes cannot do yet (docs/scaling.md), naming the key and what is allowed, and a restart
# from a single process's checkpoint; and an unstable
# run is stopped on every rank at the same step, with rank 0's output closed.
#   run_refusals.sh FJDEM SCENES_FOLDER
set -uo pipefail
fjdem=$1 scenes=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
status=0
expect() {  # expect CODE TEXT -- fjdem arguments
  local code=$1 text=$2
  shift 3
  mpirun -np 2 --oversubscribe "$fjdem" "$@" > "$work/out.txt" 2>&1
  local got=$?
  if [ $got != "$code" ] || ! grep -qF -- "$text" "$work/out.txt"; then
    echo "FAILED: fjdem $*: exit $got (expected $code), output:"; cat "$work/out.txt"; status=1
  else
    echo "ok: fjdem $* -> exit $code, \"$text\""
  fi
}
small=$scenes/tests/small_bonded_2d.toml
expect 2 'acoustic_emission.enabled = true: not yet in a run over several processes' -- \
  run "$small" --output "$work/a.h5" --set acoustic_emission.enabled=true
OMP_NUM_THREADS=1 "$fjdem" run "$small" --output "$work/c.h5" --quiet --set checkpoint.interval_steps=2000 > /dev/null
expect 2 'written by a run in one process: go on without mpirun' -- \
  run "$small" --restart "$work/c.ckpt.h5" --set checkpoint.interval_steps=2000
expect 2 'only fjdem run runs over several processes' -- pack "$small" --output "$work/a.h5"
[ -e "$work/a.h5" ] && { echo "FAILED: a refused run left $work/a.h5"; status=1; }
# Three times the critical time step, forced: the kinetic-energy check stops every rank at step 10.
expect 2 'rank 1: run stopped: kinetic-energy blow-up at step 10' -- \
  run "$small" --output "$work/b.h5" --set time.dt=7.5e-7 --set time.force_dt=true
h5ls "$work/b.h5" > /dev/null || { echo "FAILED: rank 0's output is not a readable HDF5 file"; status=1; }
exit $status
