#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (packages, Kokkos, fjdem) and runs the whole test suite on
# the Serial backend and on OpenMP with 2 threads.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
bash "$repo/scripts/setup.sh"
export OMP_PROC_BIND=spread OMP_PLACES=threads
if [ -n "${Kokkos_ROOT:-}" ]; then
  (cd "$repo/build/custom" && ctest --output-on-failure)
  exit
fi
echo "== Serial backend"
(cd "$repo/build/serial" && OMP_NUM_THREADS=1 ctest --output-on-failure -j "$(nproc)")
echo "== OpenMP backend, 2 threads"
(cd "$repo/build/openmp" && OMP_NUM_THREADS=2 ctest --output-on-failure)
