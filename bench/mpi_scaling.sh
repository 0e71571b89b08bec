#!/usr/bin/env bash
# Strong and weak scaling of the distributed time loop (docs/scaling.md, issue 21) on this machine:
# the bonded 3D red-bed step (flat joints 2 x 4, platens closing; AE and fabric off), each rank
# one thread of the Serial build, timed inside fjdem_mpi_check --rate (the steps alone, between
# barriers). Packs two cylinders of the scene's radii with bench/compare's short schedule:
# 36.5 x 73 mm (about 20,000 spheres) and 29 x 58 mm (about 10,000).
#   bench/mpi_scaling.sh                 strong: 20k on 1 and 2 ranks; weak: 10k on 1, 20k on 2
# Environment: BUILD (default build/serial, configured with FJDEM_ENABLE_MPI), STEPS (300),
# OUT (default /tmp/fjdem_mpi_scaling: the packs, reused).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${BUILD:-$repo/build/serial}
steps=${STEPS:-300}
out=${OUT:-/tmp/fjdem_mpi_scaling}
scene=$repo/scenes/ucs_3d_redbed.toml
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
mkdir -p "$out"

pack() {  # name width height
  [ -f "$out/$1.h5" ] && return
  OMP_NUM_THREADS=2 "$build/fjdem" pack "$scene" -q -o "$out/$1.h5" --set specimen.width="$2" --set specimen.height="$3" \
    --set specimen.expansion_steps=1500 --set specimen.max_relax_steps=3000 --set specimen.relax_force_ratio=0.01 > /dev/null
}
pack p20k 0.036476 0.072952
pack p10k 0.028951 0.057902

rate() {  # ranks pack width height
  mpirun -np "$1" --oversubscribe --bind-to none "$build/fjdem_mpi_check" "$scene" "$steps" --rate \
    --set specimen.width="$3" --set specimen.height="$4" --set specimen.load_from="\"$out/$2.h5\"" \
    --set acoustic_emission.enabled=false --set fabric.enabled=false
}
echo "strong scaling (the same 20k specimen):"
rate 1 p20k 0.036476 0.072952
rate 2 p20k 0.036476 0.072952
echo "weak scaling (10k spheres a rank):"
rate 1 p10k 0.028951 0.057902
rate 2 p20k 0.036476 0.072952
