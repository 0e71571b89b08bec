// Catch2 runner with Kokkos initialised once for the whole process, on whatever backend the
// linked Kokkos was built with (Serial, or OpenMP with OMP_NUM_THREADS threads).
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>
#include <Kokkos_Core.hpp>
#include <cstdlib>

int main(int argc, char* argv[]) {
  // Without these the OpenMP runtime prints a warning, which test discovery (which lists the
  // test names at build time) would read as test names. A user's own setting wins.
  setenv("OMP_PROC_BIND", "spread", 0);
  setenv("OMP_PLACES", "threads", 0);
  Kokkos::ScopeGuard kokkos(argc, argv);
  return Catch::Session().run(argc, argv);
}
