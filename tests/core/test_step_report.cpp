// The step report (core/simulation_checks.cpp): a step copies one struct to the host and reads
// nothing else back, the loads a servo steers by come with it, and a fault check's findings are
// judged from it at the next step, or before anything is read from the state that failed.
#include <catch2/catch.hpp>

#include <array>
#include <limits>
#include <string>
#include <vector>

#include "core/errors.hpp"
#include "core/simulation.hpp"
#include "core/transfer.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

constexpr int kParticles = 11;
constexpr double kRadius = 1e-3;

// Bonded disks in a row along x, squeezed between two platens, every check on.
Simulation<2> bonded_row_on_a_wall() {
  std::vector<std::array<double, 3>> x, v(kParticles, {0, 0, 0});
  for (int i = 0; i < kParticles; ++i) x.push_back({2 * kRadius * i, 0, 0});
  auto p = testing::make_particles<2>(x, v, kRadius);
  WallSet<2> walls;
  walls.count = 2;  // platens below and above, closing in: they keep a load
  for (int w = 0; w < 2; ++w) {
    const double side = w == 0 ? -1.0 : 1.0;
    walls.wall[w].point[1] = side * kRadius;
    walls.wall[w].normal[1] = -side;
    walls.wall[w].velocity[1] = -side * 0.01;  // m/s
  }
  SimulationConfig config;
  config.flat_joints = true;
  config.range = 0.1 * kRadius;
  config.local_damping = 0.7;
  config.fault_check_interval = 10;
  config.kinetic_energy_factor = 10.0;
  config.energy_error_limit = 0.5;
  Simulation<2> sim(p, walls, config);
  JointInstallation how;
  how.installation_gap = 0.1 * kRadius;
  REQUIRE(sim.install_flat_joints(how).bonded_joints == kParticles - 1);
  return sim;
}

}  // namespace

TEST_CASE("a bonded step copies one step report to the host, checks and servo loads included", "[step-report]") {
  auto sim = bonded_row_on_a_wall();
  sim.step();  // the first step may rebuild the list after the installation
  const int rebuilds = sim.neighbors().rebuilds();
  const TransferCounts before = transfer_counts();
  const int steps = 95;  // nine fault checks, launched and judged within these steps
  double load = 0.0;
  for (int s = 0; s < steps; ++s) {
    sim.begin_step();
    load = sim.wall_loads()[0].normal_force;  // what a servo reads: no transfer of its own
    sim.finish_step();
  }
  REQUIRE(sim.neighbors().rebuilds() == rebuilds);  // a rebuild reads back counts of its own
  const TransferCounts after = transfer_counts();
  CHECK(after.to_host - before.to_host == steps);
  CHECK(after.readbacks - before.readbacks == 0);
  CHECK(after.to_device - before.to_device == 0);
  CHECK(load > 0.0);  // the platen presses on the row
}

TEST_CASE("a fault found by a check stops the next step, or the first read of the state before it", "[step-report]") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::string messages[2];
  for (const int read_first : {0, 1}) {
    auto sim = bonded_row_on_a_wall();
    while (sim.step_count() % 10 != 9) sim.step();
    // A NaN spin (which moves no particle, so no rebuild looks first) before the step that ends
    // with a check: its joint forces, then its neighbours' velocities, turn NaN in that step.
    Kokkos::deep_copy(Kokkos::subview(sim.particles().omega, 4, 0), nan);
    sim.step();
    const long checked = sim.step_count();
    REQUIRE(checked % 10 == 0);
    std::string& message = messages[read_first];
    try {
      if (read_first) (void)sim.energy();  // a sample, a frame or a checkpoint would read here
      else sim.step();
    } catch (const RuntimeError& e) {
      message = e.what();
    }
    INFO(message);
    // The state scanned at the check, named at the step of the check.
    CHECK(message.find(" at step " + std::to_string(checked) + " ") != std::string::npos);
    CHECK(message.find("is not finite") != std::string::npos);
    CHECK(sim.step_count() == checked);
  }
  CHECK(messages[0] == messages[1]);
}
