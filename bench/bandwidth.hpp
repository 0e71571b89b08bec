// Memory bandwidth of the default execution space, STREAM "copy" style: b(i) = a(i) over two
// arrays of doubles, one read and one write per element. The yardstick for the bytes a joint
// element moves per step (bench/throughput.cpp, docs/gpu.md).
#pragma once
#include <Kokkos_Core.hpp>
#include <chrono>
#include <cstddef>

#include "core/compat.hpp"

namespace fjdem::bench {

// Bytes per second of the fastest of `repeats` copies (after one warm-up copy) of
// `bytes_per_array` bytes.
inline double copy_bandwidth(std::size_t bytes_per_array, int repeats = 20) {
  const long n = static_cast<long>(bytes_per_array / sizeof(double));
  Kokkos::View<double*> a("stream_a", n), b("stream_b", n);
  Kokkos::deep_copy(a, 1.0);
  double best = 1e300;
  for (int r = 0; r <= repeats; ++r) {
    compat::fence("stream start");
    const auto start = std::chrono::steady_clock::now();
    Kokkos::parallel_for("stream_copy", Kokkos::RangePolicy<Kokkos::IndexType<long>>(0, n),
                         KOKKOS_LAMBDA(long i) { b(i) = a(i); });
    compat::fence("stream copy");
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (r > 0 && seconds < best) best = seconds;  // r = 0 warms up (first touch, JIT)
  }
  return 2.0 * static_cast<double>(n) * sizeof(double) / best;
}

}  // namespace fjdem::bench
