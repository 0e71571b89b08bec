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
#     the same, absolutely.
# Everything the run decides by (wall forces, crack counts, the time step, the rebuilds) is the
# same to the bit, so the two runs take the same steps.
set -euo pipefail
fjdem=$1 ranks=$2 scene=$3
shift 3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1

"$fjdem" run "$scene" "$@" --output "$work/one.h5" --quiet > "$work/one.txt"
mpirun -np "$ranks" --oversubscribe "$fjdem" run "$scene" "$@" --output "$work/ranks.h5" --quiet > "$work/ranks.txt"

# The bound: 2 n eps, n the particles (summary), the joints of the first frame and the steps.
particles=$(awk '/^  particles / {print $NF; exit}' "$work/one.txt")
steps=$(awk '/^  steps / {print $NF; exit}' "$work/one.txt")
joints=$(h5ls -d "$work/one.h5/joint_frames/count" | awk '/Data:/ {getline; gsub(",", ""); print $1}')
n=$((particles + ${joints:-0} + steps))
bound=$(awk -v n="$n" 'BEGIN {printf "%.3g", 2 * n * 2.220446049250313e-16}')
cracks=$(h5ls "$work/one.h5/cracks/step" | sed 's/.*{\([0-9]*\).*/\1/')
echo "$ranks ranks: $particles particles, $steps steps, $cracks cracks; round-off bound 2 n eps = $bound (n = $n)"

status=0
if ! h5diff --exclude-attribute /meta --exclude-path /scene/overrides --exclude-path /time_series \
     --exclude-path /curve_analysis "$work/one.h5" "$work/ranks.h5"; then
  echo "NOT EQUAL to the bit: cracks, frames, joint frames or damage stages"; status=1
fi
[ $status = 0 ] && echo "  cracks, particle frames, joint frames, damage stages: equal to the bit"
for group in time_series curve_analysis; do
  for dataset in $(h5ls "$work/one.h5/$group" | awk '{print $1}'); do
    mode=(-p "$bound")
    [ "$dataset" = energy_error ] && mode=(-d "$bound")
    if ! h5diff "${mode[@]}" "$work/one.h5" "$work/ranks.h5" "/$group/$dataset" "/$group/$dataset" > "$work/diff.txt"; then
      echo "  /$group/$dataset beyond $bound:"; head -5 "$work/diff.txt"; status=1
    fi
  done
done
[ $status = 0 ] && echo "  time series and curve analysis within the bound: equal"
exit $status
