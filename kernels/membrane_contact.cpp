// Particles against the membrane's facets on the device: the kernels of
// kernels/membrane_contact.hpp, compiled once for Dim = 2 and 3.
#include "kernels/membrane_contact.hpp"

#include <string>

#include "core/errors.hpp"
#include "core/transfer.hpp"
#include "kernels/neighbor_search.hpp"
#include "kernels/time_step.hpp"

namespace fjdem {

template <int Dim>
int build_facet_candidates(const Particles<Dim>& p, MembraneFacets<Dim>& m, double margin) {
  const int n = p.count;
  Kokkos::View<int*> count("membrane_candidate_count", n);
  Kokkos::View<int**> candidate("membrane_candidates", n, kMaxFacetCandidates);
  Kokkos::View<double***> shear("membrane_shear", n, kMaxFacetCandidates, Dim);
  const bool has_old = m.candidate_count.extent(0) == static_cast<size_t>(n);
  auto old_count = m.candidate_count; auto old_candidate = m.candidate; auto old_shear = m.shear;
  auto x = p.x; auto radius = p.radius;
  auto state = m.node_state; auto nodes = m.facet_nodes;
  auto cell_start = m.cell_start; auto cell_facets = m.cell_facets;
  auto overflow = m.overflow;
  const FacetGrid grid = m.grid;
  Kokkos::deep_copy(overflow, 0);
  Kokkos::parallel_for("membrane_candidates", n, KOKKOS_LAMBDA(int i) {
    const Vec<Dim> xi = load<Dim>(x, i);
    int cell = 0, stride = 1;
    for (int k = 0; k < Dim; ++k) {
      const int ck = static_cast<int>((xi[k] - grid.lo[k]) / grid.cell);
      if (xi[k] < grid.lo[k] || ck >= grid.cells[k]) {
        count(i) = 0;
        return;
      }
      cell += ck * stride;
      stride *= grid.cells[k];
    }
    int found = 0;
    for (int s = cell_start(cell); s < cell_start(cell + 1); ++s) {
      const int f = cell_facets(s);
      Vec<Dim> corner[Dim];
      detail::facet_corners<Dim>(state, nodes, f, corner);
      const FacetPoint<Dim> q = closest_point_on_facet<Dim>(xi, corner);
      if (norm(xi - q.point) - radius(i) >= margin) continue;
      if (found == kMaxFacetCandidates) {
        overflow() = 1;
        break;
      }
      candidate(i, found) = f;
      for (int k = 0; k < Dim; ++k) shear(i, found, k) = 0.0;
      if (has_old)
        for (int o = 0; o < old_count(i); ++o)
          if (old_candidate(i, o) == f)
            for (int k = 0; k < Dim; ++k) shear(i, found, k) = old_shear(i, o, k);
      ++found;
    }
    count(i) = found;
  });
  m.candidate_count = count;
  m.candidate = candidate;
  m.shear = shear;
  if (m.contact_force.extent(0) != static_cast<size_t>(n)) {
    m.contact_force = Kokkos::View<double***>("membrane_contact_force", n, kMaxFacetCandidates, Dim);
    m.contact_weight = Kokkos::View<double***>("membrane_contact_weight", n, kMaxFacetCandidates, Dim);
  }

  // Gather lists: count the entries of each node, scan, fill, sort each row.
  Kokkos::View<int*> per_node("membrane_node_count", m.nodes);
  Kokkos::parallel_for("membrane_node_count", n, KOKKOS_LAMBDA(int i) {
    for (int s = 0; s < count(i); ++s)
      for (int a = 0; a < Dim; ++a) Kokkos::atomic_fetch_add(&per_node(nodes(candidate(i, s), a)), 1);
  });
  m.node_start = Kokkos::View<int*>("membrane_node_start", m.nodes + 1);
  const int total = fjdem::detail::exclusive_scan(per_node, m.node_start);
  m.node_entries = Kokkos::View<int*>("membrane_node_entries", total);
  Kokkos::View<int*> cursor("membrane_node_cursor", m.nodes);
  auto start = m.node_start; auto entries = m.node_entries;
  Kokkos::parallel_for("membrane_node_cursor", m.nodes, KOKKOS_LAMBDA(int a) { cursor(a) = start(a); });
  Kokkos::parallel_for("membrane_node_fill", n, KOKKOS_LAMBDA(int i) {
    for (int s = 0; s < count(i); ++s)
      for (int a = 0; a < Dim; ++a) {
        const int slot = Kokkos::atomic_fetch_add(&cursor(nodes(candidate(i, s), a)), 1);
        entries(slot) = (i * kMaxFacetCandidates + s) * Dim + a;
      }
  });
  fjdem::detail::sort_rows(start, entries, m.nodes);
  int overflowed = 0;
  copy_to_host(overflowed, overflow);
  if (overflowed)
    throw RuntimeError("a particle has more than " + std::to_string(kMaxFacetCandidates) +
                       " membrane facets within reach: the membrane is much finer than the particles "
                       "(raise membrane.edge_length)");
  return 2;  // the total of the scan, the overflow flag
}

template <int Dim>
void add_membrane_forces(const Particles<Dim>& p, const MembraneFacets<Dim>& m, const ContactLaw& law,
                         double fixed_stiffness, double friction, double dt, const WallPartials& partials, int slot) {
  auto partial = partials.value; auto active = partials.active;
  auto x = p.x; auto v = p.v; auto omega = p.omega; auto radius = p.radius; auto mass = p.mass;
  auto force = p.force; auto moment = p.moment;
  auto count = m.candidate_count; auto candidate = m.candidate; auto nodes = m.facet_nodes; auto edges = m.facet_edges;
  auto state = m.node_state; auto shear = m.shear; auto contact_force = m.contact_force; auto weight = m.contact_weight;
  ContactLaw facet_law = law;
  facet_law.friction = friction;
  Kokkos::parallel_for("membrane_forces", p.count, KOKKOS_LAMBDA(int i) {
    using Col = WallColumn<Dim>;
    double sums[Col::kCount];
    for (int k = 0; k < Col::kCount; ++k) sums[k] = 0.0;
    const int found = count(i);
    if (found > 0) {
      const Vec<Dim> xi = load<Dim>(x, i);
      const Vec<Dim> vi = load<Dim>(v, i);
      const Spin<Dim> wi = load<kSpinDim<Dim>>(omega, i);
      FacetGeometry<Dim> geo[kMaxFacetCandidates];
      for (int c = 0; c < found; ++c) {
        Vec<Dim> corner[Dim];
        detail::facet_corners<Dim>(state, nodes, candidate(i, c), corner);
        geo[c] = facet_geometry<Dim>(xi, radius(i), corner);
      }
      Vec<Dim> f_total = load<Dim>(force, i);
      Spin<Dim> m_total = load<kSpinDim<Dim>>(moment, i);
      const double kn = facet_normal_stiffness<Dim>(radius(i), law, fixed_stiffness);
      bool acting[kMaxFacetCandidates];
      detail::select_contacts<Dim>(i, found, geo, candidate, nodes, edges, acting);
      for (int c = 0; c < found; ++c) {
        const FacetPoint<Dim>& q = geo[c].closest;
        const bool acts = acting[c];
        Vec<Dim> fs;
        for (int k = 0; k < Dim; ++k) fs[k] = shear(i, c, k);
        Vec<Dim> facet_velocity = Vec<Dim>::zero();
        const int f = candidate(i, c);
        for (int a = 0; a < Dim; ++a)
          for (int k = 0; k < Dim; ++k) facet_velocity[k] += q.weight[a] * state(nodes(f, a), Dim + k);
        // The contact point is the closest point on the facet for both bodies, so that the
        // split conserves the moment exactly (docs/membrane.md).
        const Vec<Dim> du = (vi + cross(wi, q.point - xi)) - facet_velocity;
        const auto result = linear_contact_law<Dim>(geo[c].normal, acts ? geo[c].gap : 1.0, du, kn, mass(i),
                                                    facet_law, dt, fs);
        for (int k = 0; k < Dim; ++k) {
          shear(i, c, k) = fs[k];
          contact_force(i, c, k) = result.on_b[k];
          weight(i, c, k) = result.touching ? q.weight[k] : 0.0;
        }
        if (!result.touching) continue;
        f_total += result.on_b;
        m_total += cross(q.point - xi, result.on_b);
        for (int k = 0; k < Dim; ++k) sums[Col::kForce + k] += result.on_b[k];
        sums[Col::kNormalForce] += dot(result.on_b, geo[c].normal);
        sums[Col::kStiffness] += result.normal_stiffness;
        sums[Col::kElastic] += result.elastic_energy;
        sums[Col::kDissipated] += result.dissipated;
        sums[Col::kPower] += dot(result.on_b, facet_velocity);
      }
      store<Dim>(force, i, f_total);
      store<kSpinDim<Dim>>(moment, i, m_total);
    }
    active(i, slot) = found > 0 ? 1 : 0;
    if (found > 0)
      for (int k = 0; k < Col::kCount; ++k) partial(i, slot, k) = sums[k];
  });
}

template <int Dim>
void gather_nodal_forces(const MembraneFacets<Dim>& m) {
  auto start = m.node_start; auto entries = m.node_entries;
  auto contact_force = m.contact_force; auto weight = m.contact_weight; auto nodal = m.nodal_force;
  Kokkos::parallel_for("membrane_gather", m.nodes, KOKKOS_LAMBDA(int a) {
    Vec<Dim> f = Vec<Dim>::zero();
    for (int e = start(a); e < start(a + 1); ++e) {
      const int code = entries(e);
      const int corner = code % Dim, slot = (code / Dim) % kMaxFacetCandidates, i = code / Dim / kMaxFacetCandidates;
      for (int k = 0; k < Dim; ++k) f[k] -= weight(i, slot, corner) * contact_force(i, slot, k);
    }
    store<Dim>(nodal, a, f);
  });
}

template <int Dim>
double membrane_critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                                   const ContactLaw& law, double reach, const MembraneFacets<Dim>& m,
                                   double fixed_stiffness) {
  auto x = p.x; auto radius = p.radius; auto mass = p.mass; auto inertia = p.inertia;
  auto count = m.candidate_count;
  double smallest = 1e300;
  if (count.extent(0) != static_cast<size_t>(p.count)) return smallest;
  reduce_to_host("membrane_critical_time_step", p.count, KOKKOS_LAMBDA(int i, double& least) {
    if (count(i) == 0) return;
    ParticleStiffness k = particle_stiffness<Dim>(i, load<Dim>(x, i), radius, s, walls, law, reach);
    const double kf = facet_normal_stiffness<Dim>(radius(i), law, fixed_stiffness) *
                      compat::min(count(i), kFacetContactsForTimeStep);
    k.normal += kf;
    k.rotational += kf / law.stiffness_ratio * radius(i) * radius(i);
    const double dt_i = particle_critical_step(mass(i), inertia(i), k);
    if (dt_i < least) least = dt_i;
  }, Kokkos::Min<double>(smallest));
  return smallest;
}

template int build_facet_candidates<2>(const Particles<2>&, MembraneFacets<2>&, double);
template int build_facet_candidates<3>(const Particles<3>&, MembraneFacets<3>&, double);
template void add_membrane_forces<2>(const Particles<2>&, const MembraneFacets<2>&, const ContactLaw&, double, double,
                                     double, const WallPartials&, int);
template void add_membrane_forces<3>(const Particles<3>&, const MembraneFacets<3>&, const ContactLaw&, double, double,
                                     double, const WallPartials&, int);
template void gather_nodal_forces<2>(const MembraneFacets<2>&);
template void gather_nodal_forces<3>(const MembraneFacets<3>&);
template double membrane_critical_time_step<2>(const Particles<2>&, const ContactStore<2>&, const WallSet<2>&,
                                               const ContactLaw&, double, const MembraneFacets<2>&, double);
template double membrane_critical_time_step<3>(const Particles<3>&, const ContactStore<3>&, const WallSet<3>&,
                                               const ContactLaw&, double, const MembraneFacets<3>&, double);

}  // namespace fjdem
