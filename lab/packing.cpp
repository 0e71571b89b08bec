#include "lab/packing.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <random>

#include "io/checkpoint.hpp"
#include "core/errors.hpp"
#include "lab/specimen.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace {

// Uniform in [0, 1) from the top 53 bits: the same numbers on every platform.
double uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

double container_volume(const Scene& s) {
  const auto& sp = s.specimen;
  if (s.dimension == 2) return sp.width * sp.height;  // unit thickness
  if (sp.shape == "cylinder") return kPi * 0.25 * sp.width * sp.width * sp.height;
  return sp.width * sp.depth * sp.height;
}

// SIGINT or SIGTERM while packing (io/checkpoint.hpp): packing is not checkpointed, and no
// file has been written yet.
void stop_if_asked(const char* stage, int step) {
  const int signal_number = stop_signal();
  if (signal_number == 0) return;
  throw Interrupted(std::string("stopped by ") + (signal_number == SIGINT ? "SIGINT" : "SIGTERM") +
                        " while packing (" + stage + ", step " + std::to_string(step) +
                        "): packing is not checkpointed, and no file was written yet",
                    signal_number);
}

double ball_volume(int dimension, double r) { return dimension == 2 ? particle_volume<2>(r) : particle_volume<3>(r); }

}  // namespace

std::vector<double> draw_radii(const Scene& scene) {
  const auto& sp = scene.specimen;
  const double r_min = 2.0 * sp.mean_radius / (1.0 + sp.radius_ratio);
  const double r_max = sp.radius_ratio * r_min;
  const double target = (1.0 - sp.porosity) * container_volume(scene);
  std::mt19937_64 rng(scene.seed);
  std::vector<double> radii;
  double solid = 0.0;
  while (solid < target) {
    const double r = r_min + (r_max - r_min) * uniform(rng);
    radii.push_back(r);
    solid += ball_volume(scene.dimension, r);
    if (radii.size() > kMaxParticles) fail_key(scene, "specimen.mean_radius", "more than 5e7 particles");
  }
  // A common scale factor (within a fraction of a percent of 1) makes the porosity exact.
  const double scale = std::pow(target / solid, 1.0 / scene.dimension);
  for (double& r : radii) r *= scale;
  return radii;
}

namespace {

// The bits of `v` (below 2^21) spread out to every third bit (3D), or every second (2D, below 2^31).
std::uint64_t spread_bits(std::uint64_t v, int dimension) {
  std::uint64_t out = 0;
  const int bits = dimension == 3 ? 21 : 31;
  for (int b = 0; b < bits; ++b) out |= ((v >> b) & 1ULL) << (dimension * b);
  return out;
}

}  // namespace

void sort_along_space_filling_curve(SpecimenData& specimen) {
  const int dim = specimen.dimension;
  const size_t n = specimen.count();
  if (n < 2) return;
  double lo[3], hi[3];
  for (int k = 0; k < dim; ++k) {
    lo[k] = hi[k] = specimen.x[k];
    for (size_t i = 1; i < n; ++i) {
      lo[k] = std::min(lo[k], specimen.x[i * dim + k]);
      hi[k] = std::max(hi[k], specimen.x[i * dim + k]);
    }
  }
  // One cell size for every axis, so that the curve's cells are cubes.
  double extent = 0.0;
  for (int k = 0; k < dim; ++k) extent = std::max(extent, hi[k] - lo[k]);
  const double cells = dim == 3 ? 2097151.0 : 2147483647.0;  // 2^21 - 1, 2^31 - 1
  const double scale = extent > 0.0 ? cells / extent : 0.0;
  std::vector<std::uint64_t> code(n, 0);
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < dim; ++k)
      code[i] |= spread_bits(static_cast<std::uint64_t>((specimen.x[i * dim + k] - lo[k]) * scale), dim) << k;
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return code[a] < code[b]; });
  std::vector<double> x(n * dim), radius(n);
  for (size_t i = 0; i < n; ++i) {
    radius[i] = specimen.radius[order[i]];
    for (int k = 0; k < dim; ++k) x[i * dim + k] = specimen.x[order[i] * dim + k];
  }
  specimen.x = std::move(x);
  specimen.radius = std::move(radius);
}

template <int Dim>
SpecimenData pack_specimen(const Scene& scene, Progress& progress) {
  const auto& sp = scene.specimen;
  const std::vector<double> radii = draw_radii(scene);
  const int n = static_cast<int>(radii.size());

  // Random centres inside the container, with the reduced radii fully inside.
  std::mt19937_64 rng(scene.seed ^ 0x9e3779b97f4a7c15ULL);
  const double s0 = sp.initial_radius_scale;
  SpecimenData geometry;
  geometry.dimension = Dim;
  geometry.shape = sp.shape;
  geometry.width = sp.width;
  geometry.depth = Dim == 3 && sp.shape == "prism" ? sp.depth : (Dim == 3 ? sp.width : 1.0);
  geometry.height = sp.height;
  geometry.seed = scene.seed;
  geometry.x.resize(static_cast<size_t>(n) * Dim);
  geometry.radius = radii;
  const bool cylinder = Dim == 3 && sp.shape == "cylinder";
  const double extent[3] = {sp.width, Dim == 3 ? geometry.depth : sp.height, sp.height};
  for (int i = 0; i < n; ++i) {
    const double r = s0 * radii[i];
    double c[3];
    do {
      for (int k = 0; k < Dim; ++k) c[k] = r + (extent[k] - 2.0 * r) * uniform(rng);
    } while (cylinder && std::hypot(c[0] - 0.5 * sp.width, c[1] - 0.5 * sp.width) > 0.5 * sp.width - r);
    for (int k = 0; k < Dim; ++k) geometry.x[static_cast<size_t>(i) * Dim + k] = c[k];
  }

  Particles<Dim> p = particles_from_specimen<Dim>(geometry, scene.material.density);
  Kokkos::View<double*> final_radius("final_radius", n);
  Kokkos::deep_copy(final_radius, p.radius);
  auto radius = p.radius;
  auto scale_radii = [&](double s) {
    Kokkos::parallel_for("scale_radii", n, KOKKOS_LAMBDA(int i) { radius(i) = s * final_radius(i); });
  };
  scale_radii(s0);

  // Frictionless, damped, inside frictionless walls. Its own modulus when the scene names one, so
  // that a calibration's changes of E* do not change the specimen it fits.
  SimulationConfig config;
  config.law.modulus = sp.packing_modulus > 0 ? sp.packing_modulus : scene.material.effective_modulus;
  config.law.stiffness_ratio = scene.material.stiffness_ratio;
  config.law.radius_multiplier = scene.material.radius_multiplier;
  config.law.friction = 0.0;
  config.local_damping = 0.7;
  config.safety = scene.time.safety;
  for (int k = 0; k < Dim; ++k) {
    config.bounds_lo[k] = -0.5 * extent[k];
    config.bounds_hi[k] = 1.5 * extent[k];
  }
  Simulation<Dim> sim(p, container_walls<Dim>(sp.shape, sp.width, geometry.depth, sp.height, 0.0, 0.0), config);

  progress.begin("pack: growing radii", sp.expansion_steps);
  for (int s = 1; s <= sp.expansion_steps; ++s) {
    stop_if_asked("growing radii", s);
    scale_radii(s0 + (1.0 - s0) * static_cast<double>(s) / sp.expansion_steps);
    sim.step();
    if (s % 100 == 0) sim.update_time_step();  // 3D stiffness grows with the radius
    progress.update(s, sim.time());
  }
  sim.update_time_step();
  // Relaxation. With a locked-in stress the walls servo to it, so that the packing ends jammed
  // at a small isotropic stress (porosity then settles near the target); without, walls stay.
  const double target = sp.locked_in_stress;
  const double max_wall_speed = 0.01 * sp.mean_radius / sim.dt();
  progress.begin("pack: relaxing", sp.max_relax_steps);
  for (int s = 1; s <= sp.max_relax_steps; ++s) {
    stop_if_asked("relaxing", s);
    if (target > 0.0) servo_walls(sim.walls(), sim.wall_loads(), target, 0.5, sim.dt(), max_wall_speed, true);
    sim.step();
    progress.update(s, sim.time());
    if (s % 200 != 0 || sim.unbalanced_force_ratio() >= sp.relax_force_ratio) continue;
    const auto m = measure_specimen<Dim>(sim.walls(), sim.wall_loads());
    if (target == 0.0 || (std::fabs(m.axial_stress - target) < 0.05 * target &&
                          std::fabs(m.lateral_stress - target) < 0.05 * target))
      break;
  }
  for (int w = 0; w < sim.walls().count; ++w) {
    sim.walls().wall[w].velocity = Vec<Dim>::zero();
    sim.walls().wall[w].radial_velocity = 0.0;
  }
  progress.end();
  Kokkos::deep_copy(p.v, 0.0);
  Kokkos::deep_copy(p.omega, 0.0);

  SpecimenData packed = specimen_from_particles<Dim>(p, geometry);
  // The container as the walls left it, moved back so that it starts at the origin.
  const auto& walls = sim.walls();
  double origin[3] = {0, 0, 0};
  origin[Dim - 1] = walls.wall[kBottomPlaten].point[Dim - 1];
  packed.height = walls.wall[kTopPlaten].point[Dim - 1] - origin[Dim - 1];
  if (cylinder) {
    const auto& c = walls.wall[kFirstLateralWall];
    packed.width = packed.depth = 2.0 * c.radius;
    origin[0] = c.point[0] - c.radius;
    origin[1] = c.point[1] - c.radius;
  } else {
    for (int k = 0; k < Dim - 1; ++k) {
      const auto& lo = walls.wall[kFirstLateralWall + 2 * k];
      const auto& hi = walls.wall[kFirstLateralWall + 2 * k + 1];
      origin[k] = lo.point[k];
      (k == 0 ? packed.width : packed.depth) = hi.point[k] - lo.point[k];
    }
  }
  for (size_t i = 0; i < packed.count(); ++i)
    for (int k = 0; k < Dim; ++k) packed.x[i * Dim + k] -= origin[k];
  if (sp.remove_floaters) {
    // Floaters: fewer than Dim contacts (2 in 2D, 3 in 3D).
    const auto& contacts = sim.contacts();
    Kokkos::View<int*> degree("degree", n);
    auto first = contacts.first; auto second = contacts.second; auto touching = contacts.touching;
    Kokkos::parallel_for("degree", contacts.count, KOKKOS_LAMBDA(int c) {
      if (!touching(c)) return;
      Kokkos::atomic_fetch_add(&degree(first(c)), 1);
      Kokkos::atomic_fetch_add(&degree(second(c)), 1);
    });
    auto host_degree = mirror_on_host(degree);
    SpecimenData kept = packed;
    kept.x.clear();
    kept.radius.clear();
    for (int i = 0; i < n; ++i) {
      if (host_degree(i) < Dim) continue;
      kept.radius.push_back(packed.radius[i]);
      for (int k = 0; k < Dim; ++k) kept.x.push_back(packed.x[static_cast<size_t>(i) * Dim + k]);
    }
    kept.floaters_removed = n - static_cast<int>(kept.count());
    packed = kept;
  }

  // Packing leaves the particles in their random insertion order, which scatters neighbours
  // through memory; the test runs on them in curve order.
  sort_along_space_filling_curve(packed);

  const auto measure = measure_specimen<Dim>(sim.walls(), sim.wall_loads());
  double solid = 0.0;
  for (double r : packed.radius) solid += particle_volume<Dim>(r);
  packed.porosity = 1.0 - solid / measure.volume;
  packed.coordination = sim.coordination();
  packed.locked_in_stress = 0.5 * (measure.axial_stress + measure.lateral_stress);
  packed.mean_overlap_ratio = sim.mean_overlap() / sp.mean_radius;
  return packed;
}

template SpecimenData pack_specimen<2>(const Scene&, Progress&);
template SpecimenData pack_specimen<3>(const Scene&, Progress&);

}  // namespace fjdem
