#!/usr/bin/env bash
# Writes bench/gpu/reference_openmp.txt: the GPU check's scene (bench/gpu/bonded_3d.toml) run on
# OpenMP for seeds 1..N (default 5), one line each: seed, peak axial stress [MPa], tension and
# shear cracks. Their spread is the run-to-run spread the GPU run is judged by (compare.sh).
#   bench/gpu/make_reference.sh [FJDEM_BINARY] [SEEDS]
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
fjdem=${1:-$repo/build/openmp/fjdem}
seeds=${2:-5}
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
out=$repo/bench/gpu/reference_openmp.txt
{
  echo "# bench/gpu/bonded_3d.toml on $("$fjdem" --version 2>/dev/null | head -1 || echo fjdem), backend OpenMP," \
       "OMP_NUM_THREADS=${OMP_NUM_THREADS:-unset}, $(date -u +%Y-%m-%d)"
  echo "# seed  peak_axial_stress_MPa  tension_cracks  shear_cracks"
} > "$out.new"
for seed in $(seq 1 "$seeds"); do
  "$fjdem" run "$repo/bench/gpu/bonded_3d.toml" --set seed="$seed" --quiet -o "$scratch/run.h5" > "$scratch/summary.txt"
  value() { grep -F "$1" "$scratch/summary.txt" | head -1 | awk '{print $NF}'; }
  echo "$seed $(value "peak axial stress [MPa]") $(value "tension cracks") $(value "shear cracks")" | tee -a "$out.new"
done
mv "$out.new" "$out"
echo "wrote $out"
