// Particles against the facets of the FEM membrane (triangles in 3D, segments in 2D), on the
// device (spec: membrane-and-dic.md, Wall coupling). Each particle keeps a short list of
// candidate facets, rebuilt with the neighbour list; a contact is the linear frictional law of
// kernels/linear_contact.hpp, and its force is split among the facet's vertices by the
// barycentric weights of the contact point. Per-(particle, facet) forces are stored and gathered
// per node in a fixed order, so the nodal forces are the same on every backend (no atomics on
// floating-point values). The node positions and velocities arrive in one array per coupling
// step; the nodal forces leave in one compact array.
#pragma once
#include <Kokkos_Core.hpp>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/walls.hpp"

namespace fjdem {

constexpr int kMaxFacetCandidates = 16;  // facets within reach of one particle
// Facet contacts a particle counts for its critical step: two non-coplanar facets (a concave
// edge of the membrane, a prism corner); duplicates on shared edges and vertices are dropped.
constexpr int kFacetContactsForTimeStep = 2;
enum FacetFeature : int { kFacetFace = 0, kFacetEdge = 1, kFacetVertex = 2 };

// The closest point of a facet to a point, its barycentric weights and where it lies: inside
// (face), on edge `local` (vertices local, local + 1 mod 3) or at vertex `local`.
template <int Dim>
struct FacetPoint {
  Vec<Dim> point;
  double weight[Dim];
  int feature;
  int local;
};

namespace detail {
KOKKOS_INLINE_FUNCTION void set_facet_point(FacetPoint<3>& q, double wa, double wb, double wc, int feature, int local) {
  q.weight[0] = wa;
  q.weight[1] = wb;
  q.weight[2] = wc;
  q.feature = feature;
  q.local = local;
}
}  // namespace detail

// Ericson, Real-Time Collision Detection, 5.1.5: the Voronoi regions of the triangle in turn.
KOKKOS_INLINE_FUNCTION FacetPoint<3> closest_point_on_triangle(const Vec<3>& p, const Vec<3>& a, const Vec<3>& b,
                                                               const Vec<3>& c) {
  FacetPoint<3> q;
  const Vec<3> ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  const Vec<3> bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  const Vec<3> cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  const double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
  if (d1 <= 0.0 && d2 <= 0.0) {
    detail::set_facet_point(q, 1, 0, 0, kFacetVertex, 0);
  } else if (d3 >= 0.0 && d4 <= d3) {
    detail::set_facet_point(q, 0, 1, 0, kFacetVertex, 1);
  } else if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    detail::set_facet_point(q, 1 - v, v, 0, kFacetEdge, 0);
  } else if (d6 >= 0.0 && d5 <= d6) {
    detail::set_facet_point(q, 0, 0, 1, kFacetVertex, 2);
  } else if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    detail::set_facet_point(q, 1 - w, 0, w, kFacetEdge, 2);
  } else if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    detail::set_facet_point(q, 0, 1 - w, w, kFacetEdge, 1);
  } else {
    const double denominator = 1.0 / (va + vb + vc);
    const double v = vb * denominator, w = vc * denominator;
    detail::set_facet_point(q, 1 - v - w, v, w, kFacetFace, 0);
  }
  q.point = q.weight[0] * a + q.weight[1] * b + q.weight[2] * c;
  return q;
}

KOKKOS_INLINE_FUNCTION FacetPoint<2> closest_point_on_segment(const Vec<2>& p, const Vec<2>& a, const Vec<2>& b) {
  FacetPoint<2> q;
  const Vec<2> ab = b - a;
  const double t = compat::clamp(dot(p - a, ab) / dot(ab, ab), 0.0, 1.0);
  q.weight[0] = 1.0 - t;
  q.weight[1] = t;
  q.feature = t <= 0.0 || t >= 1.0 ? kFacetVertex : kFacetFace;
  q.local = t >= 1.0 ? 1 : 0;
  q.point = q.weight[0] * a + q.weight[1] * b;
  return q;
}

template <int Dim>
KOKKOS_INLINE_FUNCTION FacetPoint<Dim> closest_point_on_facet(const Vec<Dim>& p, const Vec<Dim> (&corner)[Dim]) {
  if constexpr (Dim == 3) return closest_point_on_triangle(p, corner[0], corner[1], corner[2]);
  else return closest_point_on_segment(p, corner[0], corner[1]);
}

// Unit normal into the specimen: the mesh orders corners so that the outward normal is
// (x1 - x0) x (x2 - x0) in 3D and (-t_y, t_x), t = x1 - x0, in 2D.
template <int Dim>
KOKKOS_INLINE_FUNCTION Vec<Dim> facet_inward_normal(const Vec<Dim> (&corner)[Dim]) {
  Vec<Dim> n;
  if constexpr (Dim == 3) {
    n = -cross(corner[1] - corner[0], corner[2] - corner[0]);
  } else {
    const Vec<2> t = corner[1] - corner[0];
    n[0] = t[1];
    n[1] = -t[0];
  }
  return (1.0 / norm(n)) * n;
}

// A particle (centre x, radius r) against a facet: the normal from the facet to the particle,
// the surface gap (< 0 overlap) and the closest point. Inside the face the normal is the facet's
// own and the distance signed, so a particle pushed past the facet is still pushed back in.
template <int Dim>
struct FacetGeometry {
  Vec<Dim> normal;
  double gap;
  FacetPoint<Dim> closest;
};

template <int Dim>
KOKKOS_INLINE_FUNCTION FacetGeometry<Dim> facet_geometry(const Vec<Dim>& x, double r, const Vec<Dim> (&corner)[Dim]) {
  FacetGeometry<Dim> g;
  g.closest = closest_point_on_facet<Dim>(x, corner);
  const Vec<Dim> d = x - g.closest.point;
  if (g.closest.feature == kFacetFace) {
    g.normal = facet_inward_normal<Dim>(corner);
    g.gap = dot(d, g.normal) - r;
  } else {
    const double distance = norm(d);
    g.normal = distance > 0.0 ? (1.0 / distance) * d : facet_inward_normal<Dim>(corner);
    g.gap = distance - r;
  }
  return g;
}

// The share of vertex a in the reaction to a contact force on the particle (barycentric split).
template <int Dim>
KOKKOS_INLINE_FUNCTION Vec<Dim> vertex_share(const FacetPoint<Dim>& q, int a, const Vec<Dim>& force_on_particle) {
  return (-q.weight[a]) * force_on_particle;
}

// Uniform cells over the facets' boxes (inflated by the reach), each listing the facets whose
// inflated box overlaps it, in increasing facet order. A particle looks only in its own cell.
struct FacetGrid {
  double lo[3] = {0, 0, 0};
  double cell = 1.0;
  int cells[3] = {1, 1, 1};
};

// Device side of the membrane.
template <int Dim>
struct MembraneFacets {
  int nodes = 0, facets = 0;
  Kokkos::View<double**> node_state;  // (nodes, 2 Dim): x then v, m and m/s
  Kokkos::View<int**> facet_nodes;    // (facets, Dim)
  Kokkos::View<int**> facet_edges;    // (facets, 3): global edge ids, edge k = corners k, k+1 (3D)
  FacetGrid grid;
  Kokkos::View<int*> cell_start, cell_facets;

  // Per particle: candidate facets (sorted) and, per candidate slot, the shear history and the
  // results of the last evaluation.
  Kokkos::View<int*> candidate_count;
  Kokkos::View<int**> candidate;                  // (particles, kMaxFacetCandidates)
  Kokkos::View<double***> shear;                  // (particles, slots, Dim), on the particle
  Kokkos::View<double***> contact_force;          // (particles, slots, Dim), on the particle
  Kokkos::View<double***> contact_weight;         // (particles, slots, Dim), 0 when no contact

  // Per node: the (particle, slot, corner) entries that load it, sorted, and the gathered force.
  Kokkos::View<int*> node_start, node_entries;    // entry = (i kMaxFacetCandidates + slot) Dim + corner
  Kokkos::View<double**> nodal_force;             // (nodes, Dim), N on the membrane
  Kokkos::View<int> overflow;
};

namespace detail {

template <int Dim>
KOKKOS_INLINE_FUNCTION void facet_corners(const Kokkos::View<double**>& state, const Kokkos::View<int**>& nodes, int f,
                                          Vec<Dim> (&corner)[Dim]) {
  for (int a = 0; a < Dim; ++a)
    for (int k = 0; k < Dim; ++k) corner[a][k] = state(nodes(f, a), k);
}

KOKKOS_INLINE_FUNCTION bool facet_has_node(const Kokkos::View<int**>& nodes, int f, int node, int corners) {
  for (int a = 0; a < corners; ++a)
    if (nodes(f, a) == node) return true;
  return false;
}

// Which touching candidates act. (1) A contact on an edge or a vertex of a facet that the
// particle touches inside its face is dropped: the face contact is the real one (a fold of the
// membrane, a prism's corner). (2) Of the rest, deepest first, a contact whose normal lies within
// 30 degrees of one already kept is the same surface seen from a neighbouring facet and is
// dropped: the vertex where six triangles meet, seen six times, or a particle pressed into a
// shallow dent of the membrane, which would otherwise overlap each facet of the dent by nearly the
// full depth. Facets meeting at a sharper angle (a prism's corner) each keep their contact.
constexpr double kCosSameSurfaceAngle = 0.866;  // cos 30 degrees

template <int Dim>
KOKKOS_INLINE_FUNCTION void select_contacts(int i, int count, const FacetGeometry<Dim>* geo,
                                            const Kokkos::View<int**>& candidate, const Kokkos::View<int**>& nodes,
                                            const Kokkos::View<int**>& edges, bool* acts) {
  bool open[kMaxFacetCandidates];
  for (int c = 0; c < count; ++c) {
    acts[c] = false;
    open[c] = geo[c].gap < 0.0;
    const FacetPoint<Dim>& q = geo[c].closest;
    if (!open[c] || q.feature == kFacetFace) continue;
    const int f = candidate(i, c);
    for (int c2 = 0; c2 < count; ++c2) {
      if (c2 == c || !(geo[c2].gap < 0.0) || geo[c2].closest.feature != kFacetFace) continue;
      const int f2 = candidate(i, c2);
      if (q.feature == kFacetEdge) {
        const int e = edges(f, q.local);
        if (edges(f2, 0) == e || edges(f2, 1) == e || edges(f2, 2) == e) open[c] = false;
      } else if (facet_has_node(nodes, f2, nodes(f, q.local), Dim)) {
        open[c] = false;
      }
    }
  }
  for (;;) {  // the deepest open contact (the first on ties), then those it shadows
    int deepest = -1;
    for (int c = 0; c < count; ++c)
      if (open[c] && (deepest < 0 || geo[c].gap < geo[deepest].gap)) deepest = c;
    if (deepest < 0) return;
    acts[deepest] = true;
    open[deepest] = false;
    for (int c = 0; c < count; ++c)
      if (open[c] && dot(geo[c].normal, geo[deepest].normal) > kCosSameSurfaceAngle) open[c] = false;
  }
}

}  // namespace detail

// Normal stiffness of a particle against a facet: the scene's value, or (0) that of a rigid wall.
template <int Dim>
KOKKOS_INLINE_FUNCTION double facet_normal_stiffness(double r, const ContactLaw& law, double fixed_stiffness) {
  return fixed_stiffness > 0.0 ? fixed_stiffness : wall_normal_stiffness<Dim>(r, law);
}

// New candidate lists for every particle: the facets within r + margin of its centre, in
// increasing order; the shear history of a (particle, facet) pair is carried over. Then the
// per-node gather lists. Returns the number of device->host copies made (counts and flags).
template <int Dim>
int build_facet_candidates(const Particles<Dim>& p, MembraneFacets<Dim>& m, double margin);

// Adds the facet forces to p.force / p.moment and leaves the per-particle sums in slot `slot` of
// partials (summed in fixed blocks with the walls' own); a particle with no facet in reach has none.
template <int Dim>
void add_membrane_forces(const Particles<Dim>& p, const MembraneFacets<Dim>& m, const ContactLaw& law,
                         double fixed_stiffness, double friction, double dt, const WallPartials& partials, int slot);

// nodal_force(a) = - sum over a's entries, in their sorted order, of weight x contact force.
template <int Dim>
void gather_nodal_forces(const MembraneFacets<Dim>& m);

// The critical step of the particles that have facets within reach (spec: flat-joint.md, Time
// step), with at most kFacetContactsForTimeStep facet contacts each; infinity when none has.
template <int Dim>
double membrane_critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                                   const ContactLaw& law, double reach, const MembraneFacets<Dim>& m,
                                   double fixed_stiffness);

extern template int build_facet_candidates<2>(const Particles<2>&, MembraneFacets<2>&, double);
extern template int build_facet_candidates<3>(const Particles<3>&, MembraneFacets<3>&, double);
extern template void add_membrane_forces<2>(const Particles<2>&, const MembraneFacets<2>&, const ContactLaw&, double,
                                            double, double, const WallPartials&, int);
extern template void add_membrane_forces<3>(const Particles<3>&, const MembraneFacets<3>&, const ContactLaw&, double,
                                            double, double, const WallPartials&, int);
extern template void gather_nodal_forces<2>(const MembraneFacets<2>&);
extern template void gather_nodal_forces<3>(const MembraneFacets<3>&);
extern template double membrane_critical_time_step<2>(const Particles<2>&, const ContactStore<2>&, const WallSet<2>&,
                                                      const ContactLaw&, double, const MembraneFacets<2>&, double);
extern template double membrane_critical_time_step<3>(const Particles<3>&, const ContactStore<3>&, const WallSet<3>&,
                                                      const ContactLaw&, double, const MembraneFacets<3>&, double);

}  // namespace fjdem
