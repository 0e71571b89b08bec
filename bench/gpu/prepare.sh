#!/usr/bin/env bash
# Run here (the Debian 12 development machine) before bench/gpu/run.sh goes to a GPU machine that
# cannot reach any package registry: fills build/gpu-carry (ignored by git, about 25 MB) with
#   kokkos-cuda/  the CUDA Kokkos 3.4 that scripts/setup.sh built (patched for CUDA 13, AMPERE80)
#   deps/         the build dependencies as installed here: headers of HDF5, Eigen, CLI11, Catch2
#                 and toml++, their libraries with every library they load (except the C and C++
#                 runtime), and small CMake package files that point at them (fjdem-deps.cmake)
# Carry build/gpu-carry with the call; run.sh uses each part only where the machine lacks it.
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
cache=${FJDEM_CACHE:-$HOME/.cache/fjdem}
carry=$repo/build/gpu-carry
rm -rf "$carry"
mkdir -p "$carry"

if [ ! -f "$cache/kokkos-cuda/.complete" ]; then
  echo "prepare: no $cache/kokkos-cuda; run scripts/setup.sh on a machine with nvcc first" >&2
  exit 1
fi
cp -rL "$cache/kokkos-cuda" "$carry/kokkos-cuda"

deps=$carry/deps
mkdir -p "$deps/include/hdf5" "$deps/lib" "$deps/cmake"
cp -a /usr/include/hdf5/serial "$deps/include/hdf5/serial"
cp -a /usr/include/eigen3 "$deps/include/eigen3"
cp -a /usr/include/CLI "$deps/include/CLI"
cp -a /usr/include/catch2 "$deps/include/catch2"
cp -a /usr/include/toml++ "$deps/include/toml++"
multiarch=/usr/lib/x86_64-linux-gnu
# The libraries and everything they load, but not what every Linux has (C, C++ and loader).
for lib in "$multiarch/libhdf5_serial.so" "$multiarch/libtomlplusplus.so.3"; do
  cp -L "$lib" "$deps/lib/$(basename "$lib")"
  ldd "$lib" | awk '$3 ~ /^\// {print $3}' | while read -r dep; do
    case $(basename "$dep") in
      libc.so.*|libm.so.*|libdl.so.*|libpthread.so.*|librt.so.*|ld-linux*|libstdc++.so.*|libgcc_s.so.*|libresolv.so.*) ;;
      *) cp -L "$dep" "$deps/lib/" ;;
    esac
  done
done
# The soname the executables will ask for.
hdf5_soname=$(objdump -p "$multiarch/libhdf5_serial.so" | awk '/SONAME/ {print $2}')
cp -L "$multiarch/libhdf5_serial.so" "$deps/lib/$hdf5_soname"
cp /usr/lib/cmake/Catch2/Catch.cmake /usr/lib/cmake/Catch2/CatchAddTests.cmake "$deps/cmake/"
cp "$repo/bench/gpu/fjdem-deps.cmake" "$deps/fjdem-deps.cmake"
echo "prepare: $(du -sh "$carry" | cut -f1) in $carry"
