# The comparison of tests/mpi/run_equals_one_process.sh and run_kill_restart.sh, sourced:
#   compare_runs ONE.h5 ONE.txt RANKS.h5 LABEL
# ONE.h5 and its summary ONE.txt from one process, RANKS.h5 from mpirun; returns 1 on a difference.
compare_runs() {
  local one=$1 one_txt=$2 ranks_h5=$3 label=$4 status=0
  # The bound: 2 n eps, n the particles (summary), the joints of the first frame and the steps.
  local particles steps joints n bound cracks mode group dataset
  particles=$(awk '/^  particles / {print $NF; exit}' "$one_txt")
  steps=$(awk '/^  steps / {print $NF; exit}' "$one_txt")
  joints=$(h5ls -d "$one/joint_frames/count" | awk '/Data:/ {getline; gsub(",", ""); print $1}')
  n=$((particles + ${joints:-0} + steps))
  bound=$(awk -v n="$n" 'BEGIN {printf "%.3g", 2 * n * 2.220446049250313e-16}')
  cracks=$(h5ls "$one/cracks/step" | sed 's/.*{\([0-9]*\).*/\1/')
  echo "$label: $particles particles, $steps steps, $cracks cracks; round-off bound 2 n eps = $bound (n = $n)"
  if ! h5diff --exclude-attribute /meta --exclude-path /scene/overrides --exclude-path /time_series \
       --exclude-path /curve_analysis "$one" "$ranks_h5"; then
    echo "  NOT EQUAL to the bit: cracks, frames, joint frames or damage stages"; status=1
  fi
  [ $status = 0 ] && echo "  cracks, particle frames, joint frames, damage stages: equal to the bit"
  for group in time_series curve_analysis; do
    for dataset in $(h5ls "$one/$group" | awk '{print $1}'); do
      mode=(-p "$bound")
      [ "$dataset" = energy_error ] && mode=(-d "$bound")
      if ! h5diff "${mode[@]}" "$one" "$ranks_h5" "/$group/$dataset" "/$group/$dataset" > /dev/null; then
        echo "  /$group/$dataset beyond $bound:"
        h5diff -v "${mode[@]}" "$one" "$ranks_h5" "/$group/$dataset" "/$group/$dataset" | sed -n 4,8p; status=1
      fi
    done
  done
  [ $status = 0 ] && echo "  time series and curve analysis within the bound"
  return $status
}
