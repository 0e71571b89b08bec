// Neighbour search kernels (kernels/neighbor_search.hpp), compiled once for Dim = 2 and 3.
#include "kernels/neighbor_search.hpp"

#include <string>

#include "core/errors.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace detail {

int exclusive_scan(const Kokkos::View<int*>& counts, const Kokkos::View<int*>& offsets) {
  const int n = static_cast<int>(counts.extent(0));
  Kokkos::parallel_scan("exclusive_scan", n, KOKKOS_LAMBDA(int i, int& partial, bool final) {
    const int c = counts(i);
    if (final) {
      offsets(i) = partial;
      if (i == n - 1) offsets(n) = partial + c;
    }
    partial += c;
  });
  int total = 0;
  if (n > 0) copy_to_host(total, Kokkos::subview(offsets, n));
  return total;
}

void sort_rows(const Kokkos::View<int*>& start, const Kokkos::View<int*>& values, int rows) {
  Kokkos::parallel_for("sort_rows", rows, KOKKOS_LAMBDA(int r) {
    const int lo = start(r), hi = start(r + 1);
    for (int a = lo + 1; a < hi; ++a) {
      const int key = values(a);
      int b = a - 1;
      while (b >= lo && values(b) > key) {
        values(b + 1) = values(b);
        --b;
      }
      values(b + 1) = key;
    }
  });
}

// Particles binned into cells of size >= the largest cutoff.
template <int Dim>
struct CellGrid {
  typename Particles<Dim>::Vectors x;
  Kokkos::View<double*> radius;
  Kokkos::View<int*> cell_of, cell_start, cell_particles;
  double reach;
  int cells[3];

  // Calls visit(j) for every j > i within reach of i, from the 3^Dim cells around i's cell.
  template <class Visit>
  KOKKOS_INLINE_FUNCTION void for_each_neighbor(int i, Visit&& visit) const {
    const int c0 = cells[0], c1 = cells[1], c2 = cells[2];
    const int cell = cell_of(i);
    const int a = cell % c0, b = (cell / c0) % c1, c = cell / (c0 * c1);
    const int dz = Dim == 3 ? 1 : 0;
    for (int kc = c - dz; kc <= c + dz; ++kc) {
      if (kc < 0 || kc >= c2) continue;
      for (int kb = b - 1; kb <= b + 1; ++kb) {
        if (kb < 0 || kb >= c1) continue;
        for (int ka = a - 1; ka <= a + 1; ++ka) {
          if (ka < 0 || ka >= c0) continue;
          const int nc = ka + c0 * (kb + c1 * kc);
          for (int s = cell_start(nc); s < cell_start(nc + 1); ++s) {
            const int j = cell_particles(s);
            if (j <= i) continue;
            double d2 = 0.0;
            for (int k = 0; k < Dim; ++k) d2 += (x(j, k) - x(i, k)) * (x(j, k) - x(i, k));
            const double cutoff = radius(i) + radius(j) + reach;
            if (d2 < cutoff * cutoff) visit(j);
          }
        }
      }
    }
  }
};

}  // namespace detail

template <int Dim>
void NeighborSearch<Dim>::restore(const typename Particles<Dim>::Vectors& x0, const Kokkos::View<double*>& r0,
                                  int rebuilds) {
  x_at_build_ = x0;
  r_at_build_ = r0;
  rebuilds_ = rebuilds;
}

template <int Dim>
void NeighborSearch<Dim>::max_excursion(const Particles<Dim>& p, const Kokkos::View<double>& worst) const {
  if (x_at_build_.extent(0) != static_cast<size_t>(p.count)) {  // needs_build says so; no old positions
    Kokkos::deep_copy(worst, 0.0);
    return;
  }
  auto x = p.x;
  auto radius = p.radius;
  auto x0 = x_at_build_;
  auto r0 = r_at_build_;
  Kokkos::parallel_reduce("max_excursion", p.count, KOKKOS_LAMBDA(int i, double& m) {
    double d2 = 0.0;
    for (int k = 0; k < Dim; ++k) d2 += (x(i, k) - x0(i, k)) * (x(i, k) - x0(i, k));
    const double e = compat::sqrt(d2) + compat::max(0.0, radius(i) - r0(i));
    // A NaN position must force a rebuild, where it is reported.
    if (!(e <= m)) m = compat::isfinite(e) ? e : 1e300;
  }, Kokkos::Max<double, Kokkos::View<double>::memory_space>(worst));
}

template <int Dim>
void NeighborSearch<Dim>::build(const Particles<Dim>& p, ContactStore<Dim>& contacts) {
  const int n = p.count;
  ++rebuilds_;
  auto x = p.x;
  auto radius = p.radius;

  // Bounding box and the largest radius.
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  for (int k = 0; k < Dim; ++k) {
    reduce_to_host("box_lo", n, KOKKOS_LAMBDA(int i, double& m) { if (x(i, k) < m) m = x(i, k); },
                            Kokkos::Min<double>(lo[k]));
    reduce_to_host("box_hi", n, KOKKOS_LAMBDA(int i, double& m) { if (x(i, k) > m) m = x(i, k); },
                            Kokkos::Max<double>(hi[k]));
  }
  double max_radius = 0.0;
  reduce_to_host("max_radius", n, KOKKOS_LAMBDA(int i, double& m) { if (radius(i) > m) m = radius(i); },
                          Kokkos::Max<double>(max_radius));
  const double reach = range_ + skin_;
  const double cell_size = 2.0 * max_radius + reach;
  long total_cells = 1;
  int cells[3] = {1, 1, 1};
  for (int k = 0; k < Dim; ++k) {
    if (!std::isfinite(lo[k]) || !std::isfinite(hi[k]))
      throw RuntimeError("a particle position is not finite (NaN or infinite): the run is unstable");
    cells[k] = static_cast<int>((hi[k] - lo[k]) / cell_size) + 1;
    total_cells *= cells[k];
  }
  if (total_cells > 64L * n + 1000000L)
    throw RuntimeError("particles spread over " + std::to_string(total_cells) +
                       " search cells: some particle has escaped the specimen and the run is unstable");

  // Bin particles into cells (counting sort).
  Kokkos::View<int*> cell_of("cell_of", n);
  Kokkos::View<int*> cell_count("cell_count", total_cells);
  Kokkos::View<int*> cell_start("cell_start", total_cells + 1);
  const double lo0 = lo[0], lo1 = lo[1], lo2 = lo[2];
  const int c0 = cells[0], c1 = cells[1], c2 = cells[2];
  Kokkos::parallel_for("bin_particles", n, KOKKOS_LAMBDA(int i) {
    const int a = detail::cell_coordinate<Dim>(x(i, 0), lo0, cell_size, c0);
    const int b = detail::cell_coordinate<Dim>(x(i, 1), lo1, cell_size, c1);
    // A plain conditional: nvcc does not let a device lambda capture lo2, c2 first inside if constexpr.
    const int c = Dim == 3 ? detail::cell_coordinate<Dim>(x(i, Dim - 1), lo2, cell_size, c2) : 0;
    const int cell = a + c0 * (b + c1 * c);
    cell_of(i) = cell;
    Kokkos::atomic_fetch_add(&cell_count(cell), 1);
  });
  detail::exclusive_scan(cell_count, cell_start);
  Kokkos::View<int*> cell_particles("cell_particles", n);
  Kokkos::View<int*> cell_cursor("cell_cursor", total_cells);
  Kokkos::parallel_for("fill_cells", n, KOKKOS_LAMBDA(int i) {
    const int cell = cell_of(i);
    cell_particles(cell_start(cell) + Kokkos::atomic_fetch_add(&cell_cursor(cell), 1)) = i;
  });

  const detail::CellGrid<Dim> grid{x, radius, cell_of, cell_start, cell_particles, reach, {c0, c1, c2}};
  Kokkos::View<int*> row_count("row_count", n);
  Kokkos::parallel_for("count_pairs", n, KOKKOS_LAMBDA(int i) {
    int found = 0;
    grid.for_each_neighbor(i, [&](int) { ++found; });
    row_count(i) = found;
  });
  Kokkos::View<int*> row_start("row_start", n + 1);
  const int pairs = detail::exclusive_scan(row_count, row_start);
  Kokkos::View<int*> second("second", pairs);
  Kokkos::parallel_for("fill_pairs", n, KOKKOS_LAMBDA(int i) {
    int slot = row_start(i);
    grid.for_each_neighbor(i, [&](int j) { second(slot++) = j; });
  });
  detail::sort_rows(row_start, second, n);
  Kokkos::View<int*> first("first", pairs);
  Kokkos::parallel_for("pair_first", n, KOKKOS_LAMBDA(int i) {
    for (int s = row_start(i); s < row_start(i + 1); ++s) first(s) = i;
  });

  match_previous(contacts, row_start, second, n);
  contacts.row_start = row_start;
  contacts.first = first;
  contacts.second = second;
  contacts.count = pairs;
  build_gather_lists(contacts, n);

  // Remember positions and radii for the skin criterion.
  x_at_build_ = typename Particles<Dim>::Vectors("x_at_build", n);
  r_at_build_ = Kokkos::View<double*>("r_at_build", n);
  Kokkos::deep_copy(x_at_build_, p.x);
  Kokkos::deep_copy(r_at_build_, p.radius);
}

template <int Dim>
void NeighborSearch<Dim>::match_previous(ContactStore<Dim>& contacts, const Kokkos::View<int*>& row_start,
                                         const Kokkos::View<int*>& second, int n) {
  const int pairs = static_cast<int>(second.extent(0));
  Kokkos::View<int*> previous("previous_index", pairs);
  auto old_start = contacts.row_start;
  auto old_second = contacts.second;
  const bool have_old = old_start.extent(0) == static_cast<size_t>(n + 1);
  Kokkos::parallel_for("match_previous", n, KOKKOS_LAMBDA(int i) {
    for (int s = row_start(i); s < row_start(i + 1); ++s) {
      int found = -1;
      if (have_old) {
        int a = old_start(i), b = old_start(i + 1) - 1;
        const int j = second(s);
        while (a <= b) {
          const int m = (a + b) / 2;
          if (old_second(m) < j) a = m + 1;
          else if (old_second(m) > j) b = m - 1;
          else { found = m; break; }
        }
      }
      previous(s) = found;
    }
  });
  contacts.previous_index = previous;
}

template <int Dim>
void NeighborSearch<Dim>::build_gather_lists(ContactStore<Dim>& contacts, int n) {
  auto first = contacts.first;
  auto second = contacts.second;
  const int pairs = contacts.count;
  Kokkos::View<int*> degree("degree", n);
  Kokkos::parallel_for("degree", pairs, KOKKOS_LAMBDA(int c) {
    Kokkos::atomic_fetch_add(&degree(first(c)), 1);
    Kokkos::atomic_fetch_add(&degree(second(c)), 1);
  });
  Kokkos::View<int*> start("particle_start", n + 1);
  detail::exclusive_scan(degree, start);
  Kokkos::View<int*> entries("particle_entries", 2 * pairs);
  Kokkos::View<int*> cursor("cursor", n);
  Kokkos::parallel_for("fill_gather", pairs, KOKKOS_LAMBDA(int c) {
    entries(start(first(c)) + Kokkos::atomic_fetch_add(&cursor(first(c)), 1)) = 2 * c;
    entries(start(second(c)) + Kokkos::atomic_fetch_add(&cursor(second(c)), 1)) = 2 * c + 1;
  });
  detail::sort_rows(start, entries, n);
  contacts.particle_start = start;
  contacts.particle_entries = entries;
}

template class NeighborSearch<2>;
template class NeighborSearch<3>;

}  // namespace fjdem
