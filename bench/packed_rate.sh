#!/usr/bin/env bash
# Loading-step rate of fjdem binaries on one packed specimen, side by side: the same method as
# bench/compare (a run of 100 steps and one of 700, timed from outside, so that start-up, reading
# the pack, joint installation and output cancel), the binaries interleaved REPEAT times and the
# best rate of each kept. For before/after figures of a change: build both, run them here in one call.
#
#   bench/packed_rate.sh PACK.h5 THREADS BINARY [BINARY ...]
#   PACK=$(mktemp -d)/pack.h5; build/openmp/fjdem pack scenes/ucs_3d_redbed.toml -o $PACK \
#     --set specimen.width=0.036476 --set specimen.height=0.072952      # about 20,000 spheres
#
# Environment: SCENE (default scenes/ucs_3d_redbed.toml), REPEAT (3), STEPS (600), and SETS, more
# --set arguments for every run (e.g. SETS="--set flat_joint.rings=1 --set flat_joint.sectors=1").
# Prints one line per binary: particles, particle-steps/s (best), and every try.
set -euo pipefail
pack=$1 threads=$2
shift 2
SCENE=${SCENE:-scenes/ucs_3d_redbed.toml}
REPEAT=${REPEAT:-3}
STEPS=${STEPS:-600}
read -r -a sets <<< "${SETS:-}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

run_steps() {  # binary K -> seconds
  local t0 t1
  t0=$(date +%s.%N)
  OMP_NUM_THREADS=$threads "$1" run "$SCENE" -q --set fabric.enabled=false --set acoustic_emission.enabled=false \
    --set output.frame_interval=0 "${sets[@]}" --set specimen.load_from="\"$pack\"" \
    --set output.sample_interval="$2" --set loading.max_axial_strain=1e-9 -o "$work/run.h5" > "$work/run.log" 2>&1 ||
    { cat "$work/run.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.4f", b - a }'
}

declare -A best tries
particles=0
for ((r = 0; r < REPEAT; ++r)); do
  for bin in "$@"; do
    a=$(run_steps "$bin" 100)
    b=$(run_steps "$bin" $((100 + STEPS)))
    particles=$(sed -n 's/^  particles  *//p' "$work/run.log" | head -1)
    rate=$(awk -v n="$particles" -v s="$STEPS" -v a="$a" -v b="$b" 'BEGIN { printf "%.4g", n * s / (b - a) }')
    tries[$bin]="${tries[$bin]:-} $rate"
    best[$bin]=$(awk -v x="${best[$bin]:-0}" -v y="$rate" 'BEGIN { print (y > x ? y : x) }')
  done
done
for bin in "$@"; do
  echo "$bin: $particles particles, $threads thread(s): best ${best[$bin]} particle-steps/s (tries:${tries[$bin]})"
done
