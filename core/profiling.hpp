// Named regions of the time loop for Kokkos Tools: bench/phase_timer.hpp splits a run's time by
// them, and any Kokkos profiling tool shows them. Without a tool attached a region costs a test
// of a callback pointer; names stay within the short-string buffer (15 characters), so none
// allocates.
#pragma once
#include <Kokkos_Core.hpp>

namespace fjdem {

class ProfilingRegion {
 public:
  explicit ProfilingRegion(const char* name) { Kokkos::Profiling::pushRegion(name); }
  ~ProfilingRegion() { Kokkos::Profiling::popRegion(); }
  ProfilingRegion(const ProfilingRegion&) = delete;
  ProfilingRegion& operator=(const ProfilingRegion&) = delete;
};

// The region names (bench/phase_timer.hpp maps them to phases).
constexpr const char* kMembraneRegion = "fjdem membrane";  // the FEM membrane and its contacts
constexpr const char* kOutputRegion = "fjdem output";      // samples, frames, checkpoints, DIC
constexpr const char* kAeRegion = "fjdem AE";              // recording finished AE events

}  // namespace fjdem
