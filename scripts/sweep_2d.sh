#!/usr/bin/env bash
# The manual sweep behind the 2D red-bed defaults (docs/calibration-2d.md): UCS runs on one
# packed specimen for pairs of effective modulus E* and bonded fraction phi_B, with the gap g0
# from the compaction-strain formula of reference-data.md. Prints one line per run.
#   scripts/sweep_2d.sh "2.5e9:0.7 2.5e9:0.85"   (default: the sweep in the doc)
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
fjdem=${FJDEM:-$repo/build/openmp/fjdem}
out=${SWEEP_DIR:-$repo/build/sweep}
mkdir -p "$out"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2} OMP_PROC_BIND=spread OMP_PLACES=threads
scene=$repo/scenes/ucs_2d_redbed.toml
specimen=$out/specimen.h5
[ -f "$specimen" ] || "$fjdem" pack "$scene" --quiet --output "$specimen" >/dev/null
pairs=${1:-"1.0e9:0.5 2.5e9:0.5 2.5e9:0.7 2.5e9:0.85 2.5e9:0.95 1.6e9:0.92"}
printf "%8s %6s %10s %9s %9s %9s %7s %8s %8s\n" "E*" "phiB" "g0" "peak" "E" "E0" "E/E0" "tension" "shear"
for pair in $pairs; do
  modulus=${pair%%:*}; bonded=${pair##*:}
  gap=$(python3 -c "print(2.45e-3 * 0.1 / (142 * (1 - $bonded)) if $bonded < 1 else 0)")
  log=$out/ucs_${modulus}_${bonded}.txt
  "$fjdem" run "$scene" --quiet --output "$out/ucs_${modulus}_${bonded}.h5" \
    --set specimen.load_from="\"$specimen\"" --set material.effective_modulus="$modulus" \
    --set flat_joint.bonded_fraction="$bonded" --set flat_joint.gap="$gap" > "$log"
  value() { grep "$1" "$log" | head -1 | awk '{print $NF}'; }
  printf "%8s %6s %10.3g %9s %9s %9s %7s %8s %8s\n" "$modulus" "$bonded" "$gap" "$(value 'peak deviator')" \
    "$(value 'E (tangent')" "$(value 'E0 (compaction')" "$(value 'E / E0')" "$(value 'tension cracks')" \
    "$(value 'shear cracks')"
done
