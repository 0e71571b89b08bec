// The contact store: every pair within reach (touching, or within the search range), in
// compressed rows by first particle (first < second, rows sorted by second). Per-contact history
// lives here and survives neighbour-list rebuilds: after a rebuild, previous_index(c) says where
// contact c was in the old list (-1 when new), and every history array is remapped with it.
// Per-particle gather lists make force summation deterministic (same order on every backend).
#pragma once
#include <Kokkos_Core.hpp>
#include <string>
#include <type_traits>

#include "core/vec.hpp"

namespace fjdem {

template <int Dim>
struct ContactStore {
  using Vectors = Kokkos::View<double* [Dim]>;
  using Spins = Kokkos::View<double* [kSpinDim<Dim>]>;

  int count = 0;     // contacts in the list
  int capacity = 0;  // allocated length of the per-contact arrays

  // The list. row_start has particles + 1 entries.
  Kokkos::View<int*> row_start, first, second;
  Kokkos::View<int*> previous_index;

  // History: shear force on `second` (global frame, kept in the tangent plane).
  Vectors shear_force;

  // Results of the last force evaluation.
  Vectors force_on_second;            // N; `first` gets the opposite
  Spins moment_on_first, moment_on_second;  // N m, about each particle centre
  Kokkos::View<double*> elastic_energy;     // J stored in the contact
  Kokkos::View<int*> touching;              // 1 when the surfaces touch

  // Per-particle gather list: entries of particle i are particle_entries(particle_start(i) ..
  // particle_start(i+1)-1), each 2*contact + side (side 0: first, 1: second), sorted.
  Kokkos::View<int*> particle_start, particle_entries;

  // What a rebuild does to a field: the list is rebuilt, history carried over by
  // previous_index, results re-sized (they are rewritten every step).
  enum class Role { kList, kHistory, kResult };
  // Every field by its name and role, once: the remap after a rebuild and checkpoint save and
  // load walk this list. visit(name, view, role).
  template <class Self, class Visit>
  static void visit_fields(Self& s, Visit&& visit) {
    visit("row_start", s.row_start, Role::kList);
    visit("first", s.first, Role::kList);
    visit("second", s.second, Role::kList);
    visit("previous_index", s.previous_index, Role::kList);
    visit("shear_force", s.shear_force, Role::kHistory);
    visit("force_on_second", s.force_on_second, Role::kResult);
    visit("moment_on_first", s.moment_on_first, Role::kResult);
    visit("moment_on_second", s.moment_on_second, Role::kResult);
    visit("elastic_energy", s.elastic_energy, Role::kResult);
    visit("touching", s.touching, Role::kResult);
    visit("particle_start", s.particle_start, Role::kList);
    visit("particle_entries", s.particle_entries, Role::kList);
  }
};

}  // namespace fjdem

namespace fjdem {

// Row `from_row` of `from` into row `to_row` of `to`, for rank-1 and rank-2 Views. A function
// rather than an if constexpr in the kernel: nvcc does not let a device lambda capture a variable
// first inside if constexpr.
template <class View>
KOKKOS_INLINE_FUNCTION void copy_row(const View& to, int to_row, const View& from, int from_row) {
  if constexpr (static_cast<int>(View::rank) == 1) {
    to(to_row) = from(from_row);
  } else {
    for (int k = 0; k < static_cast<int>(to.extent(1)); ++k) to(to_row, k) = from(from_row, k);
  }
}

// A per-contact array carried across a rebuild: row c of the result is row previous(c) of `old`
// (zero for new contacts). Works for rank-1 and rank-2 Views.
template <class View>
View remap_rows(const View& old, const Kokkos::View<int*>& previous, const char* label) {
  const int count = static_cast<int>(previous.extent(0));
  View fresh;
  if constexpr (static_cast<int>(View::rank_dynamic) == 2) {
    fresh = View(std::string(label), count, old.extent(1));
  } else {
    fresh = View(std::string(label), count);
  }
  if (old.extent(0) == 0) return fresh;
  Kokkos::parallel_for(label, count, KOKKOS_LAMBDA(int c) {
    const int p = previous(c);
    if (p >= 0) copy_row(fresh, c, old, p);
  });
  return fresh;
}

// After a rebuild: carries the history and sizes the result arrays to the new list.
template <int Dim>
void remap_contact_history(ContactStore<Dim>& s) {
  using Role = typename ContactStore<Dim>::Role;
  const int n = s.count;
  // Results are rewritten every step; grow with slack so small rebuilds do not reallocate.
  const bool grow = n > s.capacity;
  const int cap = n + n / 4 + 16;
  const auto previous = s.previous_index;
  ContactStore<Dim>::visit_fields(s, [&](const char* name, auto& view, Role role) {
    using View = std::decay_t<decltype(view)>;
    if (role == Role::kHistory) view = remap_rows(view, previous, name);
    if (role == Role::kResult && grow) view = View(std::string(name), cap);
  });
  if (grow) s.capacity = cap;
}

}  // namespace fjdem
