#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "lab/packing.hpp"
#include "core/simulation.hpp"
#include "lab/specimen.hpp"

using namespace fjdem;

namespace {

Scene small_scene() {
  Scene s;
  s.seed = 3;
  s.specimen.width = 0.008;
  s.specimen.height = 0.016;
  s.specimen.mean_radius = 0.42e-3;
  return s;
}

Simulation<2> packed_simulation(const Scene& scene, const SimulationConfig& config, double speed) {
  Progress quiet(false, 1.0);
  const SpecimenData sp = pack_specimen<2>(scene, quiet);
  Particles<2> p = particles_from_specimen<2>(sp, scene.material.density);
  auto v = Kokkos::create_mirror_view(p.v);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-speed, speed);
  for (int i = 0; i < p.count; ++i)
    for (int k = 0; k < 2; ++k) v(i, k) = u(rng);
  Kokkos::deep_copy(p.v, v);
  return Simulation<2>(p, container_walls<2>("rectangle", sp.width, 1.0, sp.height, 0.0, 0.0), config);
}

}  // namespace

TEST_CASE("an undamped frictionless elastic packing conserves total energy over 1e5 steps", "[energy]") {
  const Scene scene = small_scene();
  SimulationConfig config;
  config.law.friction = 0.0;
  config.safety = 0.2;
  Simulation<2> sim = packed_simulation(scene, config, 0.02);
  // Velocity Verlet conserves a shadow energy: the total oscillates by O((w dt)^2) but does
  // not drift. Averages over 1000-step windows remove the oscillation and leave the drift.
  auto window_mean = [&]() {
    double sum = 0;
    for (int s = 0; s < 1000; ++s) {
      sim.step();
      sum += sim.energy().stored();
    }
    return sum / 1000;
  };
  const double start = window_mean();
  sim.run(98000);
  const double end = window_mean();
  REQUIRE(sim.step_count() == 100000);
  REQUIRE(sim.neighbors().rebuilds() > 1);  // contacts were made and lost: not a frozen lattice
  const double drift = std::fabs(end - start) / start;
  INFO("relative drift " << drift);
  CHECK(drift < 1e-4);
}

TEST_CASE("energy balance closes with friction, damping and moving walls", "[energy]") {
  const Scene scene = small_scene();
  SimulationConfig config;
  config.law.friction = 0.5;
  config.law.damping_ratio = 0.05;
  config.local_damping = 0.7;
  Simulation<2> sim = packed_simulation(scene, config, 0.0);
  sim.walls().wall[1].velocity[1] = -0.05;  // top platen moves down at 5 cm/s
  sim.run(20000);
  const auto e = sim.energy();
  REQUIRE(e.wall_work > 0);
  REQUIRE(e.slip_and_viscous > 0);
  REQUIRE(e.damping > 0);
  INFO("work " << e.wall_work << " stored " << e.stored() << " slip " << e.slip_and_viscous << " damping " << e.damping);
  // Trapezoid-rule work against Verlet's kinetic energy: O(dt^2) per unit time.
  CHECK(std::fabs(e.error()) < 1e-3 * e.wall_work);
}
