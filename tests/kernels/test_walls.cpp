#include <catch2/catch.hpp>

#include <cmath>

#include "core/simulation.hpp"
#include "lab/specimen.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

// One particle at `height` above the origin (last axis), moving along x at vx.
template <int Dim>
Particles<Dim> one_particle(double r, double height, double vx) {
  std::array<double, 3> x{0, 0, 0};
  x[Dim - 1] = height;
  return testing::make_particles<Dim>({x}, {{vx, 0, 0}}, r);
}

template <int Dim>
WallSet<Dim> floor_wall(double friction) {
  WallSet<Dim> walls;
  walls.count = 1;
  walls.wall[0].normal[Dim - 1] = 1.0;
  walls.wall[0].friction = friction;
  return walls;
}

template <int Dim>
void resting_on_a_wall() {
  const double r = 2e-3, g = 9.81;
  auto p = one_particle<Dim>(r, 1.05 * r, 0.0);
  SimulationConfig config;
  config.gravity[Dim - 1] = -g;
  config.local_damping = 0.7;
  Simulation<Dim> sim(p, floor_wall<Dim>(0.3), config);
  const double weight = 2500.0 * particle_volume<Dim>(r) * g;
  sim.run(20000);
  // Damped to rest. Local damping ends in a tiny limit cycle (seen: 1e-11 to 2e-9 relative,
  // the step-to-step sign flips of -alpha |F| sign(v) near F = 0).
  CHECK(sim.wall_loads()[0].normal_force == Approx(weight).epsilon(1e-8));
  CHECK(sim.energy().kinetic < 1e-12 * weight * r);
}

// Launched without spin, slides with friction mu m g until v + omega r = 0; then rolls at
// v = v0 / (1 + m r^2 / I): 5/7 v0 for a sphere at t = 2 v0 / (7 mu g), 2/3 v0 for a disk at
// t = v0 / (3 mu g).
template <int Dim>
void slides_then_rolls() {
  const double r = 5e-3, g = 9.81, mu = 0.3, v0 = 0.1;
  SimulationConfig config;
  config.gravity[Dim - 1] = -g;
  const double m = 2500.0 * particle_volume<Dim>(r);
  const double kn = wall_normal_stiffness<Dim>(r, config.law);
  // Start at the static overlap m g / kn so the normal spring does not ring.
  auto p = one_particle<Dim>(r, r - m * g / kn, v0);
  Simulation<Dim> sim(p, floor_wall<Dim>(mu), config);
  const double shape = Dim == 2 ? 0.5 : 0.4;  // I / (m r^2)
  const double v_roll = v0 / (1.0 + shape);
  const double t_roll = (v0 - v_roll) / (mu * g);
  double t_stick = -1;
  while (sim.time() < 3 * t_roll) {
    sim.step();
    auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
    auto w = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.omega);
    // Velocity of the contact point (0, -r) along x: v + omega_z r (2D), v - omega_y r (3D).
    const double slip = v(0, 0) + (Dim == 2 ? w(0, 0) : -w(0, 1)) * r;
    if (t_stick < 0 && std::fabs(slip) < 1e-3 * v0) t_stick = sim.time();
  }
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
  REQUIRE(t_stick > 0);
  // The shear spring makes the transition last a fraction of its period (~40 steps here).
  CHECK(t_stick == Approx(t_roll).epsilon(0.02));
  // Rolling without slip keeps v; the stuck shear spring rings with a small amplitude.
  CHECK(v(0, 0) == Approx(v_roll).epsilon(0.005));
}

}  // namespace

TEST_CASE("a disk resting on a wall under gravity loads it with m g", "[walls][2d]") { resting_on_a_wall<2>(); }
TEST_CASE("a sphere resting on a wall under gravity loads it with m g", "[walls][3d]") { resting_on_a_wall<3>(); }
TEST_CASE("a disk launched without spin rolls at 2/3 v0 after v0/(3 mu g)", "[walls][friction][2d]") { slides_then_rolls<2>(); }
TEST_CASE("a sphere launched without spin rolls at 5/7 v0 after 2 v0/(7 mu g)", "[walls][friction][3d]") { slides_then_rolls<3>(); }

TEST_CASE("servo-free box walls report the stresses of a uniformly loaded specimen", "[walls]") {
  auto walls = container_walls<2>("rectangle", 0.05, 1.0, 0.1, 0.0, 0.0);
  std::vector<WallLoad<2>> loads(4);
  loads[0].normal_force = loads[1].normal_force = 2e6 * 0.05;  // 2 MPa on the platens
  loads[2].normal_force = loads[3].normal_force = 1e6 * 0.1;   // 1 MPa on the sides
  const auto m = measure_specimen<2>(walls, loads);
  CHECK(m.axial_stress == Approx(2e6));
  CHECK(m.lateral_stress == Approx(1e6));
  CHECK(m.volume == Approx(0.005));
}
