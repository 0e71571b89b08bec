#!/bin/bash
# fjdem run under mpirun against the single process (issue 21; docs/scaling.md):
#   run_equals_one_process.sh FJDEM RANKS SCENE [--set key=value ...]
# runs the scene's whole test once in one process and once on RANKS ranks (one thread each) and
# compares the two output files:
#   - to the bit: the crack table, every particle frame, the joint frames, the frame rows, the
#     damage stages and the scene;
#   - the time series and the curve analysis within the round-off of sums added in another
#     order. Energies, the unbalanced-force ratio and the lateral-strain fit are sums over
#     particles or contacts, which each rank adds over its own part and the ranks then add up;
#     each order is within (n - 1) eps of the exact sum of n terms of one sign, so the two runs
#     differ by at most 2 n eps relatively, n = the particles, contacts and steps. The energy
#     residual (energy_error) is a difference of such sums over the work put in: its bound is
#     the same, absolutely. The lateral-strain fit's sums have terms of both signs, so for it the
#     bound is not proven, only applied (measured: 2.5e-16 relative, against 4.6e-12).
# Everything the run decides by (wall forces, crack counts, the time step, the rebuilds) is the
# same to the bit, so the two runs take the same steps.
set -euo pipefail
fjdem=$1 ranks=$2 scene=$3
shift 3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
source "$(dirname "$0")/compare_runs.sh"

"$fjdem" run "$scene" "$@" --output "$work/one.h5" --quiet > "$work/one.txt"
mpirun -np "$ranks" --oversubscribe "$fjdem" run "$scene" "$@" --output "$work/ranks.h5" --quiet > "$work/ranks.txt"

compare_runs "$work/one.h5" "$work/one.txt" "$work/ranks.h5" "$ranks ranks"
