// Catch2 runner with Kokkos initialised once for the whole process, on whatever backend the
// linked Kokkos was built with (Serial, or OpenMP with OMP_NUM_THREADS threads).
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>
#include <Kokkos_Core.hpp>

int main(int argc, char* argv[]) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  return Catch::Session().run(argc, argv);
}
