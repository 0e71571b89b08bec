#!/usr/bin/env bash
# The GPU benchmark in one call (docs/gpu.md): on a machine with an NVIDIA GPU and nvcc, builds
# fjdem for CUDA, checks it (the analytic single-joint tests; a small bonded 3D specimen against
# OpenMP runs of the same scene), then times 3D bonded flat-joint specimens of growing size and the
# card's memory bandwidth. Printed, and written to $OUT (default build/gpu/out): summary.txt,
# throughput.json (every size) and logs.tar.gz (build and run logs); at most these three files.
#   bash bench/gpu/run.sh
# Environment (all optional):
#   KOKKOS_CUDA_ROOT  an installed CUDA Kokkos (3.4 patched, or 4.x); default: the carried
#                     build/gpu-carry/kokkos-cuda (bench/gpu/prepare.sh), else built from KOKKOS_SRC
#   KOKKOS_SRC        Kokkos 3.4.01 source to build from (scripts/kokkos-cuda13.patch is applied to
#                     a copy); default: build/gpu-carry/kokkos-src
#   KOKKOS_ARCH       the Kokkos arch of that build (default AMPERE80: Kokkos 3.4 knows no Hopper;
#                     an H100 runs the sm_80 PTX, compiled by the driver at load)
#   FJDEM_DEPS        a prefix with the build dependencies (bench/gpu/prepare.sh), used when the
#                     machine lacks them; default build/gpu-carry/deps
#   FJDEM_GPU_SIZES   particle counts of the benchmark (default 100000,1000000,4000000,16000000)
#   FJDEM_GPU_BUDGET  seconds from the start after which no further size is started (default 400)
#   FJDEM_GPU_DRY_RUN=1  no GPU needed: KOKKOS_CUDA_ROOT may be any Kokkos (e.g. OpenMP) and the
#                     sizes default small; proves the script's logic on a CPU machine
set -uo pipefail

repo=$(cd "$(dirname "$0")/../.." && pwd)
carry=$repo/build/gpu-carry
work=$repo/build/gpu
out=${OUT:-$work/out}
dry=${FJDEM_GPU_DRY_RUN:-0}
budget=${FJDEM_GPU_BUDGET:-400}
arch=${KOKKOS_ARCH:-AMPERE80}
jobs=$(nproc)
if [ "$dry" = 1 ]; then sizes=${FJDEM_GPU_SIZES:-2000,8000}; else sizes=${FJDEM_GPU_SIZES:-100000,1000000,4000000,16000000}; fi
logs=$work/logs
rm -rf "$logs"
mkdir -p "$work" "$out" "$logs"
summary=$out/summary.txt
: > "$summary"
failures=0

# $OUT gets few files: the summary, every size's JSON in one array, the logs in one archive.
finish() {
  local jsons=("$logs"/throughput_*.json)
  if [ -f "${jsons[0]}" ]; then
    { echo "["; local first=1; for f in "${jsons[@]}"; do [ $first = 1 ] || echo ","; cat "$f"; first=0; done; echo "]"; } \
      > "$out/throughput.json"
  fi
  tar -czf "$out/logs.tar.gz" -C "$work" logs
}
trap 'finish' EXIT

say() { printf '[%4ds] %s\n' "$SECONDS" "$*" | tee -a "$summary"; }
fail() { say "FAIL: $*"; failures=$((failures + 1)); }

# --- the machine --------------------------------------------------------------------------------
say "== machine"
if command -v nvidia-smi >/dev/null; then
  nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm,clocks.max.mem --format=csv,noheader |
    sed 's/^/GPU: /' | tee -a "$summary"
elif [ "$dry" != 1 ]; then
  say "no nvidia-smi: not a GPU machine (FJDEM_GPU_DRY_RUN=1 tests the script without one)"
  exit 1
fi
nvcc=$(command -v nvcc || ls /usr/local/cuda/bin/nvcc 2>/dev/null || true)
[ -n "$nvcc" ] && export PATH="$(dirname "$nvcc"):$PATH" && say "$("$nvcc" --version | tail -1)"
say "host: $(nproc) cores, $(c++ --version | head -1)"

# --- build dependencies: the machine's own, else the carried prefix -------------------------------
deps=${FJDEM_DEPS:-$carry/deps}
cmake_deps=()
if ! echo '#include <hdf5.h>
#include <Eigen/Core>
#include <CLI/CLI.hpp>
#include <catch2/catch.hpp>
#include <toml++/toml.h>' | c++ -std=c++17 -fsyntax-only -x c++ - -I/usr/include/hdf5/serial -I/usr/include/eigen3 \
    2>/dev/null; then
  if [ ! -f "$deps/fjdem-deps.cmake" ]; then
    say "the build dependencies (HDF5, Eigen, CLI11, Catch2, toml++) are missing and no $deps was carried"
    exit 1
  fi
  say "using the carried build dependencies in $deps"
  cmake_deps=(-DCMAKE_PROJECT_INCLUDE_BEFORE="$deps/fjdem-deps.cmake")
  export LD_LIBRARY_PATH="$deps/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi

# --- Kokkos -------------------------------------------------------------------------------------
kokkos=${KOKKOS_CUDA_ROOT:-}
if [ -z "$kokkos" ] && [ -f "$carry/kokkos-cuda/.complete" ]; then kokkos=$carry/kokkos-cuda; fi
if [ -z "$kokkos" ]; then
  src=${KOKKOS_SRC:-$carry/kokkos-src}
  [ -f "$src/CMakeLists.txt" ] || { say "no Kokkos: set KOKKOS_CUDA_ROOT or KOKKOS_SRC (or run bench/gpu/prepare.sh)"; exit 1; }
  kokkos=$work/kokkos-cuda
  if [ ! -f "$kokkos/.complete" ]; then
    say "== Kokkos 3.4 for CUDA ($arch) from $src"
    rm -rf "$work/kokkos-src" "$work/kokkos-build" "$kokkos"
    cp -r "$src" "$work/kokkos-src"
    patch -d "$work/kokkos-src" -p1 --forward --quiet < "$repo/scripts/kokkos-cuda13.patch" || true
    cmake -S "$work/kokkos-src" -B "$work/kokkos-build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$kokkos" \
      -DCMAKE_CXX_STANDARD=17 -DKokkos_ENABLE_SERIAL=ON -DKokkos_ENABLE_CUDA=ON -DKokkos_ENABLE_CUDA_LAMBDA=ON \
      -DKokkos_ARCH_"$arch"=ON -DCMAKE_CXX_COMPILER="$work/kokkos-src/bin/nvcc_wrapper" > "$logs/kokkos-build.log" 2>&1 &&
      cmake --build "$work/kokkos-build" -j "$jobs" >> "$logs/kokkos-build.log" 2>&1 &&
      cmake --install "$work/kokkos-build" >> "$logs/kokkos-build.log" 2>&1 && touch "$kokkos/.complete" ||
      { tail -30 "$logs/kokkos-build.log"; say "Kokkos build failed"; exit 1; }
  fi
fi
say "Kokkos: $kokkos"

# --- fjdem --------------------------------------------------------------------------------------
say "== building fjdem (fjdem, fjdem_tests, benchmarks) with $jobs jobs"
build=$work/fjdem
cuda_flag=-DFJDEM_ENABLE_CUDA=ON
[ "$dry" = 1 ] && cuda_flag=-DFJDEM_ENABLE_CUDA=OFF
if ! { cmake -S "$repo" -B "$build" -DCMAKE_BUILD_TYPE=Release -DKokkos_ROOT="$kokkos" "$cuda_flag" "${cmake_deps[@]}" &&
       cmake --build "$build" -j "$jobs" --target fjdem fjdem_tests fjdem_bench_throughput fjdem_bench_bandwidth; } \
     > "$logs/build.log" 2>&1; then
  grep -E "error|Error" "$logs/build.log" | head -40
  say "fjdem build failed (logs.tar.gz: build.log)"
  exit 1
fi
say "built"

# --- correctness --------------------------------------------------------------------------------
say "== analytic single-joint tests (fjdem_tests \"[flat-joint]~[laboratory]~[backends]\")"
if "$build/fjdem_tests" "[flat-joint]~[laboratory]~[backends]" > "$logs/tests_flat_joint.log" 2>&1; then
  say "$(grep -E "^All tests passed|test cases" "$logs/tests_flat_joint.log" | tail -1)"
else
  tail -40 "$logs/tests_flat_joint.log"
  fail "single-joint tests (logs.tar.gz: tests_flat_joint.log)"
fi

say "== small bonded 3D specimen (bench/gpu/bonded_3d.toml) against OpenMP"
if "$build/fjdem" run "$repo/bench/gpu/bonded_3d.toml" --quiet -o "$work/bonded_3d.h5" > "$logs/bonded_3d.txt" 2>&1; then
  grep -E "particles|flat joints installed|peak axial stress|tension cracks|shear cracks|steps \(after|stop:" \
    "$logs/bonded_3d.txt" | tee -a "$summary"
  bash "$repo/bench/gpu/compare.sh" "$logs/bonded_3d.txt" "$repo/bench/gpu/reference_openmp.txt" | tee -a "$summary"
  [ "${PIPESTATUS[0]}" = 0 ] || fail "bonded 3D specimen differs from OpenMP beyond the run-to-run spread"
else
  tail -20 "$logs/bonded_3d.txt"
  fail "bonded 3D specimen run"
fi

# --- throughput ---------------------------------------------------------------------------------
say "== memory bandwidth (STREAM copy)"
"$build/fjdem_bench_bandwidth" --max-mib "$([ "$dry" = 1 ] && echo 64 || echo 4096)" 2>&1 | tee "$logs/bandwidth.txt" |
  tee -a "$summary"
say "== throughput: 3D bonded flat-joint lattices (8 elements per joint)"
IFS=, read -r -a size_list <<< "$sizes"
for n in "${size_list[@]}"; do
  if [ "$SECONDS" -gt "$budget" ]; then say "time budget ($budget s) spent: no run of $n particles"; break; fi
  steps=200
  [ "$n" -ge 4000000 ] && steps=100
  say "-- $n particles, $steps steps (+20 fenced steps for the phase split)"
  if ! "$build/fjdem_bench_throughput" --dims 3 --contacts bonded --sizes "$n" --steps "$steps" --phase-steps 20 \
       --stream-mib "$([ "$dry" = 1 ] && echo 64 || echo 1024)" --json "$logs/throughput_$n.json" \
       > "$logs/throughput_$n.txt" 2>&1; then
    tail -5 "$logs/throughput_$n.txt"
    say "$n particles did not run (out of memory?): the largest size is the one before"
    break
  fi
  grep -v "^JSON" "$logs/throughput_$n.txt" | tee -a "$summary"
done

say "== done in $SECONDS s, $failures failure(s); results in $out"
[ "$failures" = 0 ]
