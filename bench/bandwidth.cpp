// Measured memory bandwidth (STREAM copy) of the default execution space, for arrays of
// 16 MiB up to --max-mib (default 1024): the figure bytes per joint-step are compared with.
//   fjdem_bench_bandwidth [--max-mib M]
#include <Kokkos_Core.hpp>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench/bandwidth.hpp"

int main(int argc, char** argv) {
  setenv("OMP_PROC_BIND", "spread", 0);
  setenv("OMP_PLACES", "threads", 0);
  Kokkos::ScopeGuard kokkos(argc, argv);
  long max_mib = 1024;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--max-mib" && a + 1 < argc) max_mib = std::stol(argv[++a]);
  }
  std::printf("backend %s, STREAM copy (b = a, doubles)\n", Kokkos::DefaultExecutionSpace::name());
  std::printf("%12s %14s\n", "MiB/array", "GB/s");
  for (long mib = 16; mib <= max_mib; mib *= 4) {
    const double bandwidth = fjdem::bench::copy_bandwidth(static_cast<std::size_t>(mib) << 20);
    std::printf("%12ld %14.1f\n", mib, bandwidth / 1e9);
  }
  return 0;
}
