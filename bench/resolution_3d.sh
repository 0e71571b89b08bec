#!/usr/bin/env bash
# The 3D resolution study of docs/accuracy.md: the red-bed UCS (scenes/ucs_3d_redbed.toml, its
# micro-parameters unchanged) packed and run at each mean radius given, with the initial gap g0
# scaled to the spheres along the axis as the scene's own comment says (g0 = eps0 L / ((n - 1)
# (1 - phi_B)), n = H / 2R, so g0 is proportional to 1 / (n - 1)). Prints one table row per radius:
# particles, E, E0, peak, b (whole catalogue and before the peak, maximum likelihood), the AE
# events over the former 32-source limit, steps and the wall time of packing and of the test.
#   bench/resolution_3d.sh [RADIUS_MM ...]     (default 1.8 1.5 1.2; 0.81 is the scene as shipped)
# Environment: FJDEM (default build/openmp/fjdem), OMP_NUM_THREADS (default 2), OUT (default
# /tmp/fjdem_resolution_3d: packs, run files and logs).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
fjdem=${FJDEM:-$repo/build/openmp/fjdem}
out=${OUT:-/tmp/fjdem_resolution_3d}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
scene=$repo/scenes/ucs_3d_redbed.toml
mkdir -p "$out"
radii=("$@")
[ ${#radii[@]} -gt 0 ] || radii=(1.8 1.5 1.2)

value() {  # summary file, row label: the row's first number
  grep -F "  $2 " "$1" | head -1 | sed "s/^ *$(printf '%s' "$2" | sed 's/[][\.*^$/]/\\&/g') *//" | awk '{print $1}'
}

echo "| mean radius [mm] | spheres | E [MPa] | E0 [MPa] | peak [MPa] | b, whole | b, before peak | events over 32 sources (cracks) | steps | pack [s] | test [s] |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for r_mm in "${radii[@]}"; do
  # g0 of the scene (2.7e-5 m at 0.81 mm, n = 62) scaled by (62 - 1) / (n - 1).
  gap=$(python3 -c "n = 100.0 / (2 * $r_mm); print('%.4g' % (2.7e-5 * 61.0 / (n - 1.0)))")
  sets=(--set "specimen.mean_radius=${r_mm}e-3" --set "flat_joint.gap=$gap")
  tag=r${r_mm}
  start=$SECONDS
  "$fjdem" pack "$scene" "${sets[@]}" -q -o "$out/$tag.pack.h5" > "$out/$tag.pack.txt"
  pack_s=$((SECONDS - start))
  start=$SECONDS
  "$fjdem" run "$scene" "${sets[@]}" --set "specimen.load_from=$out/$tag.pack.h5" -q -o "$out/$tag.h5" \
    > "$out/$tag.run.txt"
  test_s=$((SECONDS - start))
  s=$out/$tag.run.txt
  b_whole=$(grep -F "AE b, whole catalogue, maximum likelihood" "$s" | sed 's/.*likelihood: *//' | awk '{print $1, $2, $3}')
  b_pre=$(grep -F "AE b, before the peak (stages 1-5, own Mc), maximum likelihood" "$s" | sed 's/.*likelihood: *//' | awk '{print $1, $2, $3}')
  over=$(grep -F "AE events over 32 sources" "$s" | sed 's/.*sources *//')
  echo "| $r_mm | $(value "$s" particles) | $(value "$s" "E (tangent, 40-60% peak) [MPa]") |" \
       "$(value "$s" "E0 (compaction stage) [MPa]") | $(value "$s" "peak axial stress [MPa]") | $b_whole | $b_pre |" \
       "$over | $(value "$s" "steps (after packing)") | $pack_s | $test_s |"
done
