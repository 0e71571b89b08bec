// The execution spaces a test runs its device code on: every space of the Kokkos build
// (fjdem_test_spaces.hpp, written by CMake from Kokkos_DEVICES), so that the single-contact law
// tests run on the GPU in a CUDA build and on Serial and OpenMP in an OpenMP build. Tests that
// run a whole Simulation use the build's default space, which is the GPU in a CUDA build.
#pragma once
#include <Kokkos_Core.hpp>
#include <tuple>

#include <fjdem_test_spaces.hpp>  // EnabledSpaces, written by CMakeLists.txt

namespace fjdem::testing {

template <class F, class Result, class Memory>
struct RunOnce {
  F f;
  Kokkos::View<Result, Memory> out;
  KOKKOS_INLINE_FUNCTION void operator()(int) const { out() = f(); }
};

// f() evaluated once on Space, its result copied back: f is a KOKKOS_LAMBDA returning a plain
// value type (no host pointers inside).
template <class Space, class F>
auto run_on(const F& f) -> decltype(f()) {
  using Result = decltype(f());
  using Memory = typename Space::memory_space;
  Kokkos::View<Result, Memory> out("run_on");
  Kokkos::parallel_for("run_on", Kokkos::RangePolicy<Space>(0, 1), RunOnce<F, Result, Memory>{f, out});
  Result host;
  Kokkos::deep_copy(host, out);
  return host;
}

}  // namespace fjdem::testing
