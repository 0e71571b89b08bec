#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine for fjdem and builds it.
#   scripts/setup.sh            install packages, build Kokkos (Serial, Serial+OpenMP), build fjdem
# Environment:
#   FJDEM_CACHE   where Kokkos source and builds are cached (default ~/.cache/fjdem)
#   Kokkos_ROOT   use this installed Kokkos (e.g. a CUDA build) instead of building one;
#                 then only build/custom is made
#   KOKKOS_SRC    build Kokkos from this source folder instead of Debian's trilinos source package
#   FJDEM_BUILD_TYPE  CMake build type (default Release)
#   FJDEM_NATIVE  1: also build build/native, OpenMP with -march=native (this machine's vector
#                 unit: AVX2/AVX-512 and FMA on most servers); its results differ from the generic
#                 builds' in the last bits (FMA contraction), and its binaries run only on such CPUs
#   FJDEM_MPI     1 (default): build/serial also builds the MPI halo and its mpirun checks
#                 (FJDEM_ENABLE_MPI, docs/scaling.md); 0: no MPI anywhere. The fjdem binaries never
#                 link MPI: a single-process run is the same either way
#   FJDEM_CUDA_CHECK  1: also build a CUDA Kokkos and compile all of fjdem for CUDA in build/cuda
#                 (nothing runs; needs nvcc); 0: skip; default (auto): 1 where nvcc is found
#                 (docs/gpu.md)
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
cache=${FJDEM_CACHE:-$HOME/.cache/fjdem}
build_type=${FJDEM_BUILD_TYPE:-Release}
jobs=$(nproc)
mkdir -p "$cache"

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

packages=(build-essential cmake libeigen3-dev libhdf5-dev hdf5-tools catch2 libcli11-dev
          libtomlplusplus-dev ca-certificates xz-utils
          python3-h5py python3-matplotlib  # fjdem report (scripts/report/)
          libopenmpi-dev openmpi-bin)      # the distributed time loop's checks (FJDEM_MPI)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  as_root apt-get update -q
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# Kokkos source: Debian packs Kokkos 3.4 inside the trilinos source package. Its binary package
# is Serial-only and its CMake export is broken, so we build the source ourselves, once.
fetch_kokkos_source() {
  local src_dir=$cache/kokkos-src
  if [ -f "$src_dir/CMakeLists.txt" ]; then echo "$src_dir"; return; fi
  local apt_dir=$cache/apt
  mkdir -p "$apt_dir/lists/partial" "$apt_dir/cache/archives/partial" "$apt_dir/download"
  # A private deb-src list derived from the system's own sources; /etc is not touched.
  local sys_sources=/etc/apt/sources.list.d/debian.sources
  if [ -f "$sys_sources" ]; then
    sed 's/^Types: deb$/Types: deb-src/' "$sys_sources" > "$apt_dir/src.sources"
  else
    grep '^deb ' /etc/apt/sources.list | sed 's/^deb /deb-src /' > "$apt_dir/src.list"
  fi
  local list_file
  list_file=$(ls "$apt_dir"/src.sources "$apt_dir"/src.list 2>/dev/null | head -1)
  local opts=(-o "Dir::Etc::SourceList=$list_file" -o Dir::Etc::SourceParts=/dev/null
              -o "Dir::State::Lists=$apt_dir/lists" -o "Dir::Cache=$apt_dir/cache")
  apt-get "${opts[@]}" update -q >&2
  (cd "$apt_dir/download" && apt-get "${opts[@]}" source --download-only trilinos >&2)
  local tarball
  tarball=$(ls "$apt_dir"/download/trilinos_*.orig.tar.* | head -1)
  local top
  top=$(tar -tf "$tarball" | head -1 | cut -d/ -f1)
  mkdir -p "$cache/extract"
  tar -xf "$tarball" -C "$cache/extract" "$top/packages/kokkos"
  rm -rf "$src_dir"
  mv "$cache/extract/$top/packages/kokkos" "$src_dir"
  rm -rf "$cache/extract" "$apt_dir/download"
  echo "$src_dir"
}

build_kokkos() {  # name, extra cmake args...
  local name=$1; shift
  local prefix=$cache/kokkos-$name
  if [ -f "$prefix/.complete" ]; then return; fi
  local src=${KOKKOS_SRC:-$(fetch_kokkos_source)}
  echo "setup: building Kokkos ($name) from $src"
  rm -rf "$cache/build-kokkos-$name" "$prefix"
  cmake -S "$src" -B "$cache/build-kokkos-$name" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_CXX_STANDARD=17 -DKokkos_ENABLE_SERIAL=ON "$@" >/dev/null
  cmake --build "$cache/build-kokkos-$name" -j "$jobs" >/dev/null
  cmake --install "$cache/build-kokkos-$name" >/dev/null
  rm -rf "$cache/build-kokkos-$name"
  touch "$prefix/.complete"
}

# nvcc for the CUDA compile check: CUDA's default place first, then PATH.
find_nvcc() {
  if [ -x /usr/local/cuda/bin/nvcc ]; then echo /usr/local/cuda/bin/nvcc; else command -v nvcc || true; fi
}

# A CUDA Kokkos (Serial host + CUDA, sm_80) built with its own nvcc_wrapper. Kokkos 3.4.01 needs
# scripts/kokkos-cuda13.patch for CUDA 13 (applied to a copy of the source; it is a no-op for older
# CUDA). Ampere's sm_80 code carries PTX, which newer cards (H100) compile when loading it.
build_kokkos_cuda() {
  local prefix=$cache/kokkos-cuda
  if [ -f "$prefix/.complete" ]; then return; fi
  local src=${KOKKOS_SRC:-$(fetch_kokkos_source)}
  local patched=$cache/kokkos-cuda-src
  rm -rf "$patched"
  cp -r "$src" "$patched"
  if grep -q 'set(Kokkos_VERSION_MAJOR 3)' "$patched/CMakeLists.txt" &&
     grep -q 'set(Kokkos_VERSION_MINOR 4)' "$patched/CMakeLists.txt"; then
    patch -d "$patched" -p1 --forward --quiet < "$repo/scripts/kokkos-cuda13.patch"
  fi
  KOKKOS_SRC=$patched build_kokkos cuda -DKokkos_ENABLE_CUDA=ON -DKokkos_ENABLE_CUDA_LAMBDA=ON \
    -DKokkos_ARCH_AMPERE80=ON -DCMAKE_CXX_COMPILER="$patched/bin/nvcc_wrapper"
  rm -rf "$patched"  # the install has its own nvcc_wrapper
}

build_fjdem() {  # build dir, Kokkos prefix, extra cmake args...
  local dir=$1 prefix=$2; shift 2
  cmake -S "$repo" -B "$dir" -DCMAKE_BUILD_TYPE="$build_type" -DKokkos_ROOT="$prefix" "$@" >/dev/null
  cmake --build "$dir" -j "$jobs"
}

if [ -n "${Kokkos_ROOT:-}" ]; then
  build_fjdem "$repo/build/custom" "$Kokkos_ROOT"
else
  build_kokkos serial
  build_kokkos openmp -DKokkos_ENABLE_OPENMP=ON
  mpi=OFF
  [ "${FJDEM_MPI:-1}" = 0 ] || mpi=ON
  build_fjdem "$repo/build/serial" "$cache/kokkos-serial" -DFJDEM_ENABLE_MPI=$mpi
  build_fjdem "$repo/build/openmp" "$cache/kokkos-openmp" -DFJDEM_SERIAL_REFERENCE="$repo/build/serial/fjdem" \
    -DFJDEM_CHECK_HEADERS=OFF  # the Serial build checks the headers
  if [ "${FJDEM_NATIVE:-0}" = 1 ]; then
    build_fjdem "$repo/build/native" "$cache/kokkos-openmp" -DFJDEM_NATIVE=ON \
      -DFJDEM_BUILD_TESTS=OFF
  fi
  nvcc=$(find_nvcc)
  cuda_check=${FJDEM_CUDA_CHECK:-auto}
  if [ "$cuda_check" = 0 ]; then
    :
  elif [ -z "$nvcc" ]; then
    echo "setup: no nvcc (looked in /usr/local/cuda/bin and PATH): CUDA compile check skipped"
    [ "$cuda_check" != 1 ] || exit 1
  else
    echo "== CUDA compile check (no GPU run): Kokkos CUDA (sm_80) and all of fjdem with $nvcc"
    export PATH="$(dirname "$nvcc"):$PATH"  # nvcc_wrapper calls nvcc
    start=$SECONDS
    build_kokkos_cuda
    # The host compiler stays CMAKE_CXX_COMPILER: Kokkos's launcher hands every file that
    # includes Kokkos to nvcc_wrapper.
    build_fjdem "$repo/build/cuda" "$cache/kokkos-cuda" -DFJDEM_ENABLE_CUDA=ON
    echo "== CUDA compile check passed ($(( (SECONDS - start) / 60 )) min $(( (SECONDS - start) % 60 )) s)"
  fi
fi
