// The time-integration errors against the time step (docs/accuracy.md, written by bench/run_all):
//   1. two particles colliding head-on: the contact duration against pi sqrt(m*/k) and the
//      restitution against 1 (linear spring, no damping);
//   2. an undamped, frictionless 2D packing shaken at random: the drift of the total energy
//      over the same simulated time (--drift-steps at the smallest dt).
// Both for dt = safety x critical, safety 0.1 ... 0.8, with the wall time of each. Prints
// Markdown tables.
//   fjdem_bench_accuracy [--drift-steps N]
#include <Kokkos_Core.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "lab/packing.hpp"
#include "core/simulation.hpp"
#include "lab/specimen.hpp"

namespace {

using Clock = std::chrono::steady_clock;
const std::vector<double> kSafeties = {0.1, 0.2, 0.4, 0.8};

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Disks of radius r approaching at +-speed along x, 1 um apart; the dt is the engine's own.
void contact_duration(double safety) {
  const double r = 1e-3, speed = 0.05;
  fjdem::Particles<2> p(2);
  auto x = Kokkos::create_mirror_view(p.x);
  auto v = Kokkos::create_mirror_view(p.v);
  auto radius = Kokkos::create_mirror_view(p.radius);
  for (int i = 0; i < 2; ++i) {
    x(i, 0) = i * (2 * r + 1e-6);
    x(i, 1) = 0.0;
    v(i, 0) = i == 0 ? speed : -speed;
    v(i, 1) = 0.0;
    radius(i) = r;
  }
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.v, v);
  Kokkos::deep_copy(p.radius, radius);
  fjdem::assign_mass(p, 2500.0);
  fjdem::SimulationConfig config;
  config.law.friction = 0.0;
  config.safety = safety;
  const double kn = fjdem::pair_normal_stiffness<2>(r, r, config.law);
  const double m = 2500.0 * fjdem::particle_volume<2>(r);
  const double duration = fjdem::kPi * std::sqrt(0.5 * m / kn);
  const auto start = Clock::now();
  fjdem::Simulation<2> sim(p, fjdem::WallSet<2>{}, config);
  // Onset and loss at the gap's zero crossings, interpolated linearly within the step, so that
  // the error is the integrator's, not that of sampling whole steps.
  auto gap = [&]() {
    auto xh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
    return (xh(1, 0) - xh(0, 0)) - 2 * r;
  };
  double begin = -1, end = -1, before = gap();
  while (sim.time() < 3 * duration && end < 0) {
    const double t0 = sim.time();
    sim.step();
    const double now = gap();
    const double crossing = t0 + (sim.time() - t0) * before / (before - now);
    if (before > 0 && now <= 0) begin = crossing;
    if (begin >= 0 && before <= 0 && now > 0) end = crossing;
    before = now;
  }
  const double wall = seconds_since(start);
  auto vh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
  const double restitution = (vh(1, 0) - vh(0, 0)) / (2 * speed);
  std::printf("| %.1f | %.3g | %.1f | %+.2f %% | %.1e | %.3g |\n", safety, sim.dt(), duration / sim.dt(),
              100.0 * ((end - begin) - duration) / duration, std::fabs(restitution - 1.0), wall);
}

// The packing of tests/core/test_energy.cpp: 8 x 16 mm, mean radius 0.42 mm, velocities up to
// 0.02 m/s, frictionless, undamped, between fixed walls.
void energy_drift(double safety, long steps) {
  fjdem::Scene scene;
  scene.seed = 3;
  scene.specimen.width = 0.008;
  scene.specimen.height = 0.016;
  scene.specimen.mean_radius = 0.42e-3;
  fjdem::Progress quiet(false, 1.0);
  const fjdem::SpecimenData sp = fjdem::pack_specimen<2>(scene, quiet);
  fjdem::Particles<2> p = fjdem::particles_from_specimen<2>(sp, scene.material.density);
  auto v = Kokkos::create_mirror_view(p.v);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.02, 0.02);
  for (int i = 0; i < p.count; ++i)
    for (int k = 0; k < 2; ++k) v(i, k) = u(rng);
  Kokkos::deep_copy(p.v, v);
  fjdem::SimulationConfig config;
  config.law.friction = 0.0;
  config.safety = safety;
  fjdem::Simulation<2> sim(p, fjdem::container_walls<2>("rectangle", sp.width, 1.0, sp.height, 0.0, 0.0), config);
  // The total oscillates by O((w dt)^2) about a shadow energy; means over 1000-step windows
  // leave the drift.
  auto window_mean = [&]() {
    double sum = 0;
    for (int s = 0; s < 1000; ++s) {
      sim.step();
      sum += sim.energy().stored();
    }
    return sum / 1000;
  };
  const auto start = Clock::now();
  const double first = window_mean();
  sim.run(steps - 2000);
  const double last = window_mean();
  std::printf("| %.1f | %d | %ld | %+.2e | %.3g |\n", safety, p.count, steps, (last - first) / first, seconds_since(start));
}

}  // namespace

int main(int argc, char** argv) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  long drift_steps = 80000;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--drift-steps" && a + 1 < argc) drift_steps = std::stol(argv[++a]);
  }
  std::printf("backend %s, %d thread(s)\n\n", Kokkos::DefaultExecutionSpace::name(),
              Kokkos::DefaultExecutionSpace().concurrency());
  std::printf("| safety | dt [s] | steps per contact | contact duration error | restitution error | wall [s] |\n");
  std::printf("| --- | --- | --- | --- | --- | --- |\n");
  for (double s : kSafeties) contact_duration(s);
  std::printf("\n| safety | disks | steps | energy drift (last - first window) / first | wall [s] |\n");
  std::printf("| --- | --- | --- | --- | --- |\n");
  // The same simulated time for every dt: drift_steps at the smallest.
  for (double s : kSafeties) energy_drift(s, static_cast<long>(drift_steps * kSafeties.front() / s));
  return 0;
}
