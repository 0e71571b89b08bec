#include "lab/scene_check.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/particles.hpp"
#include "core/simulation.hpp"
#include "coupling/membrane.hpp"
#include "io/output.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/membrane_contact.hpp"
#include "kernels/time_step.hpp"
#include "lab/laboratory_test.hpp"
#include "lab/packing.hpp"

namespace fjdem {

namespace {

std::string number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.4g", v);
  return text;
}

// The specimen a run starts from, as far as the checks need it: read from specimen.load_from,
// or the radii packing will draw and the scene's sizes.
SpecimenData specimen_of(const Scene& scene) {
  if (!scene.specimen.load_from.empty()) return read_specimen(scene.specimen.load_from);
  SpecimenData s;
  s.dimension = scene.dimension;
  s.shape = scene.specimen.shape;
  s.width = scene.specimen.width;
  s.depth = scene.specimen.depth;
  s.height = scene.specimen.height;
  s.radius = draw_radii(scene);
  return s;
}

void check_specimen_file(const Scene& scene, const SpecimenData& specimen) {
  if (scene.specimen.load_from.empty()) return;
  if (specimen.dimension != scene.dimension)
    fail_key(scene, "specimen.load_from",
             "holds a " + std::to_string(specimen.dimension) + "D specimen, the scene is " +
                 std::to_string(scene.dimension) + "D",
             "dimension");
  if (scene.loading.mode == "brazilian" && scene.dimension == 3 && specimen.shape != "cylinder")
    fail_key(scene, "specimen.load_from",
             "holds a " + specimen.shape + "; a 3D Brazilian disc is cut from a cylinder", "loading.mode");
}

template <int Dim>
void check_time_step(const Scene& scene, const SpecimenData& specimen) {
  if (!(scene.time.dt > 0) || scene.time.force_dt || specimen.radius.empty()) return;
  const double smallest = *std::min_element(specimen.radius.begin(), specimen.radius.end());
  const double estimate = estimated_critical_dt<Dim>(scene, smallest);
  if (scene.time.dt > estimate)
    fail_key(scene, "time.dt",
             "is above the critical time step, estimated at " + number(estimate) +
                 " s from the smallest radius (" + number(smallest) +
                 " m), the density and the contact stiffness (the run computes it exactly after packing); "
                 "use a smaller dt, time.dt = 0 (automatic) or time.force_dt = true");
}

// 2D virtual DIC lays a grid over the specimen's face; its spacing must fit in it. (The default,
// 6 mean radii, always does: a specimen is at least 10 across.)
void check_dic_grid(const Scene& scene, const SpecimenData& specimen) {
  if (!scene.dic.enabled || scene.dimension != 2 || !(scene.dic.spacing > 0)) return;
  // A Brazilian disc is cut from the specimen: its face is at most its diameter across.
  const double face = std::min(specimen.width, specimen.height);
  if (scene.dic.spacing < face) return;
  fail_key(scene, "dic.spacing", "must be below the specimen's width and height (" + number(face) + " m)");
}

// The membrane's facets must not be much finer than the particles: a particle holds at most
// kMaxFacetCandidates facets within reach (r + skin). Spheres of the largest radius touching the
// membrane at the facets of its middle row count them on the mesh the run will build. Past a
// sure lower bound (the patch of radius rho = sqrt((r + skin)^2 - r^2) a tangent sphere reaches,
// over the area of one facet) the mesh is not built: it could be huge.
template <int Dim>
void check_membrane_mesh(const Scene& scene, const SpecimenData& specimen) {
  if (!scene.membrane.enabled || specimen.radius.empty()) return;
  double mean_radius = 0.0;
  for (double r : specimen.radius) mean_radius += r / specimen.radius.size();
  const double largest = *std::max_element(specimen.radius.begin(), specimen.radius.end());
  const double edge = scene.membrane.edge_length > 0 ? scene.membrane.edge_length : 5.0 * mean_radius;
  const double reach = largest + kDefaultSkinRadii * mean_radius;
  const double rho = std::sqrt(reach * reach - largest * largest);
  double most = Dim == 3 ? 2.0 * kPi * rho * rho / (edge * edge) : 2.0 * rho / edge;
  if (most <= kMaxFacetCandidates) {
    const MembraneMesh<Dim> mesh =
        lateral_membrane_mesh<Dim>(specimen.shape, specimen.width, specimen.depth, specimen.height, edge);
    auto corners = [&](std::size_t f, Vec<Dim> (&corner)[Dim]) {
      for (int a = 0; a < Dim; ++a)
        for (int k = 0; k < Dim; ++k) corner[a][k] = mesh.reference(k, mesh.elements[f][a]);
    };
    const int middle = mesh.rows / 2;
    for (std::size_t f = 0; f < mesh.elements.size(); ++f) {
      if (mesh.row[mesh.elements[f][0]] != middle) continue;
      Vec<Dim> corner[Dim], centroid{};
      corners(f, corner);
      for (int a = 0; a < Dim; ++a) centroid += (1.0 / Dim) * corner[a];
      const Vec<Dim> inward = largest * facet_inward_normal<Dim>(corner);
      // Touching the facet's middle, and above its first node, where several facets meet.
      for (const Vec<Dim>& touch : {centroid, corner[0]}) {
        const Vec<Dim> centre = touch + inward;
        int within = 0;
        for (std::size_t g = 0; g < mesh.elements.size(); ++g) {
          Vec<Dim> other[Dim];
          corners(g, other);
          within += norm(centre - closest_point_on_facet<Dim>(centre, other).point) < reach;
        }
        most = std::max(most, static_cast<double>(within));
      }
    }
  }
  if (most <= kMaxFacetCandidates) return;
  fail_key(scene, "membrane.edge_length",
           "is too fine for the particles: one of the largest radius (" + number(largest) + " m) touching the membrane "
           "would reach " + std::to_string(static_cast<long>(most)) + " facets, at most " +
           std::to_string(kMaxFacetCandidates) + " are allowed; raise membrane.edge_length, or 0 for 5 mean radii");
}

}  // namespace

template <int Dim>
double estimated_critical_dt(const Scene& scene, double smallest_radius) {
  const ContactLaw law = loading_config(scene, smallest_radius).law;
  const double mass = scene.material.density * particle_volume<Dim>(smallest_radius);
  ParticleStiffness k;
  k.normal = wall_normal_stiffness<Dim>(smallest_radius, law);
  // A membrane facet may be stiffer than a wall (membrane.contact_stiffness).
  if (scene.membrane.enabled) k.normal = std::max(k.normal, scene.membrane.contact_stiffness);
  k.rotational = k.normal / law.stiffness_ratio * smallest_radius * smallest_radius;
  return particle_critical_step(mass, particle_inertia<Dim>(mass, smallest_radius), k);
}

template double estimated_critical_dt<2>(const Scene&, double);
template double estimated_critical_dt<3>(const Scene&, double);

void check_scene(const Scene& scene) {
  const SpecimenData specimen = specimen_of(scene);
  check_specimen_file(scene, specimen);
  if (scene.dimension == 2)
    check_time_step<2>(scene, specimen);
  else
    check_time_step<3>(scene, specimen);
  check_dic_grid(scene, specimen);
  if (scene.dimension == 2)
    check_membrane_mesh<2>(scene, specimen);
  else
    check_membrane_mesh<3>(scene, specimen);
}

}  // namespace fjdem
