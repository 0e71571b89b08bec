// Every host<->device copy and every read-back of a reduction goes through these helpers, which
// count them (LAMMPS KOKKOS's sync/modify discipline): on a GPU each one is a synchronisation.
// `fjdem_bench_throughput --phases` prints them per step. Fills (deep_copy of a value into a
// View) and reductions into device Views are neither: they stay plain Kokkos calls.
#pragma once
#include <Kokkos_Core.hpp>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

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

// A device View holding `values`.
template <class T>
Kokkos::View<T*> device_copy(const std::string& label, const std::vector<T>& values) {
  Kokkos::View<T*> view(label, values.size());
  auto host = Kokkos::create_mirror_view(view);
  for (std::size_t k = 0; k < values.size(); ++k) host(k) = values[k];
  copy_to_device(view, host);
  return view;
}

// 0, 1, ..., n - 1: the rows of a View filled from the start.
inline std::vector<int> first_rows(std::size_t n) {
  std::vector<int> rows(n);
  for (std::size_t r = 0; r < n; ++r) rows[r] = static_cast<int>(r);
  return rows;
}

// Rows to_rows[r] of `to` become rows from_rows[r] of `from`, on the host; a row is all that lies
// under the first index (Views of rank 1 to 3; `to` keeps its other rows). The halo's regathers
// (core/halo_mpi.cpp) and Simulation::adopt_particles move per-particle rows with it.
template <class View>
void copy_rows(const View& from, const std::vector<int>& from_rows, const View& to, const std::vector<int>& to_rows) {
  constexpr int rank = static_cast<int>(View::rank);
  static_assert(rank >= 1 && rank <= 3, "copy_rows: Views of rank 1 to 3");
  const auto source = mirror_on_host(from);
  auto target = mirror_on_host(to);
  for (std::size_t r = 0; r < to_rows.size(); ++r) {
    const int i = from_rows[r], j = to_rows[r];
    if constexpr (rank == 1) {
      target(j) = source(i);
    } else {
      for (std::size_t a = 0; a < source.extent(1); ++a) {
        if constexpr (rank == 2) target(j, a) = source(i, a);
        else
          for (std::size_t b = 0; b < source.extent(2); ++b) target(j, a, b) = source(i, a, b);
      }
    }
  }
  copy_to_device(to, target);
}

}  // namespace fjdem
