#include "lab/specimen.hpp"

#include <algorithm>
#include <cmath>

#include "core/errors.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace {

template <int Dim>
Wall<Dim> plane(int axis, double position, double direction, double friction) {
  Wall<Dim> w;
  w.kind = kPlaneWall;
  w.point[axis] = position;
  w.normal[axis] = direction;
  w.friction = friction;
  return w;
}

// Moves a wall so that the stress on it approaches the target: the force change per step is
// gain x the force error (PFC's servo), capped at max_speed.
template <int Dim>
void servo_wall(Wall<Dim>& wall, const WallLoad<Dim>& load, double area, double target_stress, double gain,
                double dt, double max_speed) {
  const double force_error = target_stress * area - load.normal_force;
  double speed = load.stiffness > 0.0 ? gain * force_error / (load.stiffness * dt) : max_speed;
  speed = std::max(-max_speed, std::min(max_speed, speed));
  if (wall.kind == kCylinderWall) {
    wall.radial_velocity = -speed;  // inward = shrinking
  } else {
    wall.velocity = speed * wall.normal;
  }
}

// Area of each wall for the stress it carries.
template <int Dim>
double wall_area(const WallSet<Dim>& walls, int w, const SpecimenMeasure& m) {
  const auto& wall = walls.wall[w];
  if (wall.kind == kCylinderWall) return 2.0 * kPi * wall.radius * m.height;
  if (w == kBottomPlaten || w == kTopPlaten) return m.volume / m.height;
  if (Dim == 2) return m.height;
  // Prism: the face spans the height and the other lateral extent.
  const int axis = (w - kFirstLateralWall) / 2;
  const int other = kFirstLateralWall + 2 * (1 - axis);
  return m.height * (walls.wall[other + 1].point[1 - axis] - walls.wall[other].point[1 - axis]);
}

}  // namespace

template <int Dim>
WallSet<Dim> container_walls(const std::string& shape, double width, double depth, double height,
                             double platen_friction, double lateral_friction) {
  constexpr int axis = Dim - 1;
  WallSet<Dim> set;
  set.wall[set.count++] = plane<Dim>(axis, 0.0, 1.0, platen_friction);
  set.wall[set.count++] = plane<Dim>(axis, height, -1.0, platen_friction);
  if (Dim == 2 || shape == "prism") {
    set.wall[set.count++] = plane<Dim>(0, 0.0, 1.0, lateral_friction);
    set.wall[set.count++] = plane<Dim>(0, width, -1.0, lateral_friction);
    if (Dim == 3) {
      set.wall[set.count++] = plane<Dim>(1, 0.0, 1.0, lateral_friction);
      set.wall[set.count++] = plane<Dim>(1, depth, -1.0, lateral_friction);
    }
  } else if (shape == "cylinder") {
    Wall<Dim> c;
    c.kind = kCylinderWall;
    c.point[0] = 0.5 * width;
    c.point[1] = 0.5 * width;
    c.radius = 0.5 * width;
    c.friction = lateral_friction;
    set.wall[set.count++] = c;
  } else {
    throw InputError("specimen.shape = \"" + shape + "\": not a " + std::to_string(Dim) + "D container");
  }
  return set;
}

template <int Dim>
SpecimenMeasure measure_specimen(const WallSet<Dim>& walls, const std::vector<WallLoad<Dim>>& loads) {
  constexpr int axis = Dim - 1;
  SpecimenMeasure m;
  m.height = walls.wall[kTopPlaten].point[axis] - walls.wall[kBottomPlaten].point[axis];
  double axial_area = 0.0;
  double lateral_force_per_area = 0.0;  // sum over lateral walls of force / area
  int lateral_walls = 0;
  if (walls.wall[kFirstLateralWall].kind == kCylinderWall) {
    const double r = walls.wall[kFirstLateralWall].radius;
    axial_area = kPi * r * r;
    m.lateral_size = 2.0 * r;
    lateral_force_per_area = loads.empty() ? 0.0 : loads[kFirstLateralWall].normal_force / (2.0 * kPi * r * m.height);
    lateral_walls = 1;
  } else {
    double extent[2] = {1.0, 1.0};  // 2D: unit thickness in the second slot
    for (int pair = 0; kFirstLateralWall + 2 * pair + 1 < walls.count; ++pair) {
      const int a = kFirstLateralWall + 2 * pair;
      extent[pair] = walls.wall[a + 1].point[pair] - walls.wall[a].point[pair];
    }
    axial_area = extent[0] * extent[1];
    m.lateral_size = Dim == 2 ? extent[0] : 0.5 * (extent[0] + extent[1]);
    for (int pair = 0; kFirstLateralWall + 2 * pair + 1 < walls.count; ++pair) {
      const int a = kFirstLateralWall + 2 * pair;
      const double face = m.height * (Dim == 2 ? 1.0 : extent[1 - pair]);
      if (!loads.empty()) lateral_force_per_area += (loads[a].normal_force + loads[a + 1].normal_force) / face;
      lateral_walls += 2;
    }
  }
  m.volume = axial_area * m.height;
  if (!loads.empty()) {
    m.axial_stress = 0.5 * (loads[kBottomPlaten].normal_force + loads[kTopPlaten].normal_force) / axial_area;
    m.lateral_stress = lateral_walls > 0 ? lateral_force_per_area / lateral_walls : 0.0;
  }
  return m;
}

template <int Dim>
Particles<Dim> particles_from_specimen(const SpecimenData& specimen, double density) {
  if (specimen.dimension != Dim)
    throw InputError("the specimen is " + std::to_string(specimen.dimension) + "D but the scene is " +
                     std::to_string(Dim) + "D (dimension)");
  const int n = static_cast<int>(specimen.count());
  Particles<Dim> p(n);
  auto x = Kokkos::create_mirror_view(p.x);
  auto r = Kokkos::create_mirror_view(p.radius);
  for (int i = 0; i < n; ++i) {
    r(i) = specimen.radius[i];
    for (int k = 0; k < Dim; ++k) x(i, k) = specimen.x[static_cast<size_t>(i) * Dim + k];
  }
  copy_to_device(p.x, x);
  copy_to_device(p.radius, r);
  assign_mass(p, density);
  return p;
}

template <int Dim>
SpecimenData specimen_from_particles(const Particles<Dim>& particles, const SpecimenData& geometry) {
  SpecimenData s = geometry;
  s.dimension = Dim;
  auto x = Kokkos::create_mirror_view(particles.x);
  auto r = Kokkos::create_mirror_view(particles.radius);
  copy_to_host(x, particles.x);
  copy_to_host(r, particles.radius);
  s.x.assign(static_cast<size_t>(particles.count) * Dim, 0.0);
  s.radius.assign(particles.count, 0.0);
  for (int i = 0; i < particles.count; ++i) {
    s.radius[i] = r(i);
    for (int k = 0; k < Dim; ++k) s.x[static_cast<size_t>(i) * Dim + k] = x(i, k);
  }
  return s;
}

template <int Dim>
void servo_walls(WallSet<Dim>& walls, const std::vector<WallLoad<Dim>>& loads, double target_stress, double gain,
                 double dt, double max_speed, bool platens_too) {
  const auto m = measure_specimen<Dim>(walls, loads);
  for (int w = platens_too ? 0 : kFirstLateralWall; w < walls.count; ++w)
    servo_wall(walls.wall[w], loads[w], wall_area(walls, w, m), target_stress, gain, dt, max_speed);
}

template <int Dim>
double particle_lateral_strain(const Particles<Dim>& p, const typename Particles<Dim>::Vectors& x_ref,
                               HaloHook<Dim>* halo) {
  constexpr int kLateral = Dim - 1;
  using Sums = compat::SumArray<4 * kLateral>;  // per axis: sum x, sum u, sum x u, sum x x
  auto x = p.x;
  Kokkos::View<int*> rows;  // the particle of each row of x_ref
  if (halo) rows = device_copy("owned_rows", halo->owned_rows());
  const bool by_row = halo != nullptr;
  Sums sums;
  reduce_to_host("particle_lateral_strain", x_ref.extent(0), KOKKOS_LAMBDA(int r, Sums& s) {
    const int i = by_row ? rows(r) : r;
    for (int k = 0; k < kLateral; ++k) {
      const double x0 = x_ref(r, k), u = x(i, k) - x_ref(r, k);
      s.v[4 * k] += x0;
      s.v[4 * k + 1] += u;
      s.v[4 * k + 2] += x0 * u;
      s.v[4 * k + 3] += x0 * x0;
    }
  }, Kokkos::Sum<Sums>(sums));
  if (halo) halo->sum_over_ranks(sums.v, 4 * kLateral);  // in rank order: not the one process's bits
  const double n = halo ? halo->total_particles() : p.count;
  double strain = 0.0;
  for (int k = 0; k < kLateral; ++k) {
    const double* s = &sums.v[4 * k];
    const double denominator = n * s[3] - s[0] * s[0];
    strain -= denominator > 0 ? (n * s[2] - s[0] * s[1]) / denominator : 0.0;
  }
  return strain / kLateral;
}

template double particle_lateral_strain<2>(const Particles<2>&, const Particles<2>::Vectors&, HaloHook<2>*);
template double particle_lateral_strain<3>(const Particles<3>&, const Particles<3>::Vectors&, HaloHook<3>*);
template void servo_walls<2>(WallSet<2>&, const std::vector<WallLoad<2>>&, double, double, double, double, bool);
template void servo_walls<3>(WallSet<3>&, const std::vector<WallLoad<3>>&, double, double, double, double, bool);
template WallSet<2> container_walls<2>(const std::string&, double, double, double, double, double);
template WallSet<3> container_walls<3>(const std::string&, double, double, double, double, double);
template SpecimenMeasure measure_specimen<2>(const WallSet<2>&, const std::vector<WallLoad<2>>&);
template SpecimenMeasure measure_specimen<3>(const WallSet<3>&, const std::vector<WallLoad<3>>&);
template Particles<2> particles_from_specimen<2>(const SpecimenData&, double);
template Particles<3> particles_from_specimen<3>(const SpecimenData&, double);
template SpecimenData specimen_from_particles<2>(const Particles<2>&, const SpecimenData&);
template SpecimenData specimen_from_particles<3>(const Particles<3>&, const SpecimenData&);

}  // namespace fjdem
