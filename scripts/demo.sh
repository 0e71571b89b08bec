#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (packages, Kokkos, fjdem) and runs the default scene.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
FJDEM_CUDA_CHECK=${FJDEM_CUDA_CHECK:-0} bash "$repo/scripts/setup.sh"  # the demo needs no CUDA compile check
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-$(nproc)} OMP_PROC_BIND=spread OMP_PLACES=threads
fjdem=$repo/build/openmp/fjdem
[ -x "$fjdem" ] || fjdem=$repo/build/custom/fjdem
"$fjdem" run "$repo/scenes/ucs_2d_redbed.toml" --output "${FJDEM_OUTPUT:-$repo/build/default.h5}" "$@"
