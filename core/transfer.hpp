// Every host<->device copy and every read-back of a reduction goes through these helpers, which
// count them (LAMMPS KOKKOS's sync/modify discipline): on a GPU each one is a synchronisation.
// `fjdem_bench_throughput --phases` prints them per step. Fills (deep_copy of a value into a
// View) and reductions into device Views are neither: they stay plain Kokkos calls.
#pragma once
#include <Kokkos_Core.hpp>
#include <string>
#include <utility>

namespace fjdem {

struct TransferCounts {
  long readbacks = 0;  // reductions whose result the host waits for
  long to_host = 0;    // copies device -> host
  long to_device = 0;  // copies host -> device
};

// Process-wide, host only (host code runs on one thread).
inline TransferCounts& transfer_counts() {
  static TransferCounts counts;
  return counts;
}

// A reduction into host scalars or a host reducer: the host waits for its result.
template <class... Args>
void reduce_to_host(const std::string& label, Args&&... args) {
  ++transfer_counts().readbacks;
  Kokkos::parallel_reduce(label, std::forward<Args>(args)...);
}

// `to` is a host View or a host scalar (for a rank-0 View), hence taken by forwarding reference.
template <class Destination, class Source>
void copy_to_host(Destination&& to, const Source& from) {
  ++transfer_counts().to_host;
  Kokkos::deep_copy(std::forward<Destination>(to), from);
}

template <class Destination, class Source>
void copy_to_device(const Destination& to, const Source& from) {
  ++transfer_counts().to_device;
  Kokkos::deep_copy(to, from);
}

// A host copy of a View (a new mirror, or the View itself where it already lives on the host).
template <class View>
auto mirror_on_host(const View& view) {
  ++transfer_counts().to_host;
  return Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
}

}  // namespace fjdem
