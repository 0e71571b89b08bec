// Neighbour search on the device: cell binning and a Verlet list with a skin. A pair (i < j) is
// listed when |xi - xj| < ri + rj + range + skin, where `range` is the largest gap at which the
// contact model still acts (0 for touching contacts, the installation gap for flat joints).
// The list is rebuilt only when some particle has moved (plus grown) more than half the skin.
#pragma once
#include <Kokkos_Core.hpp>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"

namespace fjdem {

namespace detail {

// offsets(i) = sum of counts(0..i-1); offsets has counts.extent(0) + 1 entries. Returns the total.
int exclusive_scan(const Kokkos::View<int*>& counts, const Kokkos::View<int*>& offsets);

// Sorts values(start(r) .. start(r+1)-1) ascending for every row r. Rows are short (a few tens).
void sort_rows(const Kokkos::View<int*>& start, const Kokkos::View<int*>& values, int rows);

template <int Dim>
KOKKOS_INLINE_FUNCTION int cell_coordinate(double x, double lo, double cell_size, int cells) {
  const int c = static_cast<int>((x - lo) / cell_size);
  return compat::clamp(c, 0, cells - 1);
}

}  // namespace detail

template <int Dim>
class NeighborSearch {
 public:
  NeighborSearch(double skin, double range) : skin_(skin), range_(range) {}

  double skin() const { return skin_; }
  double range() const { return range_; }
  int rebuilds() const { return rebuilds_; }

  // The skin criterion's reference (positions and radii at the last build): a checkpoint keeps
  // it, so that a restarted run rebuilds the list at the same steps as an uninterrupted one.
  const typename Particles<Dim>::Vectors& positions_at_build() const { return x_at_build_; }
  const Kokkos::View<double*>& radii_at_build() const { return r_at_build_; }
  void restore(const typename Particles<Dim>::Vectors& x0, const Kokkos::View<double*>& r0, int rebuilds);

  // Largest displacement plus radius growth of any particle since the last build, into `worst`
  // on the device: the time loop reads it with the rest of its step report.
  void max_excursion(const Particles<Dim>& p, const Kokkos::View<double>& worst) const;
  // Whether the list must be rebuilt after that excursion: more than half the skin, or a new
  // particle count. After a build, history is remapped through contacts.previous_index by the
  // caller's models.
  bool needs_build(const Particles<Dim>& p, double excursion) const {
    return x_at_build_.extent(0) != static_cast<size_t>(p.count) || excursion > 0.5 * skin_;
  }

  void build(const Particles<Dim>& p, ContactStore<Dim>& contacts);

  // Steps of build(). Public only because nvcc does not allow device lambdas in private member
  // functions.
  // previous_index(c) = position of the same pair in the old list, or -1.
  static void match_previous(ContactStore<Dim>& contacts, const Kokkos::View<int*>& row_start,
                             const Kokkos::View<int*>& second, int n);

  static void build_gather_lists(ContactStore<Dim>& contacts, int n);

 private:
  double skin_;
  double range_;
  int rebuilds_ = 0;
  typename Particles<Dim>::Vectors x_at_build_;
  Kokkos::View<double*> r_at_build_;
};

extern template class NeighborSearch<2>;
extern template class NeighborSearch<3>;

}  // namespace fjdem
