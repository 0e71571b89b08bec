// Cost of the fabric probe (docs/fabric.md), two ways, on whatever backend Kokkos was built with:
// 1. per call: a bonded simple-cubic lattice (as bench/throughput.cpp, every touching pair a flat
//    joint, 8 elements) times one time step, one fabric row (tensor sums and measures of the three
//    classes) and one rose; the row's cost over sample_interval steps is the time-series overhead.
// 2. per run (--scene FILE): the scene's test with fabric off and on, on one packed specimen, the
//    best of --repeat runs each (the machine may be shared).
//   fjdem_bench_fabric [--particles N] [--steps S] [--calls C] [--scene FILE --repeat R]
#include <Kokkos_Core.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>

#include "bench/packed_scene.hpp"
#include "lab/laboratory.hpp"
#include "core/simulation.hpp"
#include "lab/specimen.hpp"
#include "analysis/fabric.hpp"
#include "kernels/fabric.hpp"

namespace {

// The measures of every class, as a run's fabric sample computes them.
template <int Dim>
std::array<fjdem::FabricMeasures, fjdem::kFabricClasses> measures_of(fjdem::ContactFabric<Dim>& fabric,
                                                                      const fjdem::Simulation<Dim>& sim) {
  const auto sums = fabric.sums(sim.particles(), sim.contacts(), sim.joints());
  std::array<fjdem::FabricMeasures, fjdem::kFabricClasses> out;
  for (int c = 0; c < fjdem::kFabricClasses; ++c) out[c] = fjdem::fabric_measures(sums[c], Dim, fabric.loading_axis());
  return out;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

template <int Dim>
void per_call(int target, long steps, int calls) {
  const int side = static_cast<int>(std::ceil(std::pow(target, 1.0 / Dim)));
  int n = 1;
  for (int k = 0; k < Dim; ++k) n *= side;
  const double r = 0.5e-3, spacing = 1.98 * r;
  fjdem::Particles<Dim> p(n);
  auto x = Kokkos::create_mirror_view(p.x);
  auto v = Kokkos::create_mirror_view(p.v);
  auto radius = Kokkos::create_mirror_view(p.radius);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> spread(0.98, 1.0), speed(-1e-3, 1e-3);
  for (int i = 0; i < n; ++i) {
    int rest = i;
    for (int k = 0; k < Dim; ++k) {
      x(i, k) = r + spacing * (rest % side);
      rest /= side;
      v(i, k) = speed(rng);
    }
    radius(i) = r * spread(rng);
  }
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.v, v);
  Kokkos::deep_copy(p.radius, radius);
  fjdem::assign_mass(p, 2500.0);
  const double size = spacing * (side - 1) + 2 * r;
  fjdem::SimulationConfig config;
  config.local_damping = 0.7;
  config.flat_joints = true;
  config.range = 0.1 * r;
  fjdem::Simulation<Dim> sim(p, fjdem::container_walls<Dim>(Dim == 2 ? "rectangle" : "prism", size, size, size, 0.3, 0.3),
                             config);
  fjdem::JointInstallation how;
  how.installation_gap = 0.1 * r;
  how.bonded_fraction = 0.9;
  sim.install_flat_joints(how);
  sim.run(20);  // warm-up
  fjdem::ContactFabric<Dim> fabric(36, Dim - 1);
  measures_of(fabric, sim);
  fabric.rose(sim.particles(), sim.contacts(), sim.joints());
  // Interleaved rounds, best of each: the machine may be shared.
  double step = 1e300, row = 1e300, rose = 1e300;
  for (int round = 0; round < 3; ++round) {
    auto start = std::chrono::steady_clock::now();
    sim.run(steps);
    fjdem::compat::fence("bench steps");
    step = std::min(step, seconds_since(start) / steps);
    start = std::chrono::steady_clock::now();
    for (int c = 0; c < calls; ++c) measures_of(fabric, sim);
    row = std::min(row, seconds_since(start) / calls);
    start = std::chrono::steady_clock::now();
    for (int c = 0; c < calls; ++c) fabric.rose(sim.particles(), sim.contacts(), sim.joints());
    rose = std::min(rose, seconds_since(start) / calls);
  }
  std::printf("%dD bonded lattice, %d particles, %d contacts: step %.3g s, fabric row %.3g s (%.3f steps), "
              "rose %.3g s (%.3f steps); time-series overhead at output.sample_interval = 200: %.4f\n",
              Dim, n, sim.contacts().count, step, row, row / step, rose, rose / step, row / (200 * step));
}

int per_run(const std::string& scene_path, int repeat) {
  const std::string load_specimen = fjdem::bench::pack_once(scene_path, {}, "fjdem_bench_fabric_specimen.h5");
  fjdem::RunOptions options;
  options.quiet = true;
  double seconds[2] = {1e300, 1e300};
  long steps[2] = {0, 0};
  for (int r = 0; r < repeat; ++r)
    for (int on = 0; on < 2; ++on) {
      const fjdem::Scene one =
          fjdem::load_scene(scene_path, {load_specimen, std::string("fabric.enabled=") + (on ? "true" : "false")});
      options.output = fjdem::bench::temporary_file("fjdem_bench_fabric_" + std::to_string(on) + ".h5");
      const auto summary = fjdem::run_scene(one, options);
      seconds[on] = std::min(seconds[on], summary.wall_seconds);
      steps[on] = summary.steps;
    }
  std::printf("%s, best of %d: without fabric %ld steps %.3f s, with fabric %ld steps %.3f s: ratio %.3f\n",
              scene_path.c_str(), repeat, steps[0], seconds[0], steps[1], seconds[1], seconds[1] / seconds[0]);
  return steps[0] == steps[1] ? 0 : 1;  // fabric must not change the run
}

}  // namespace

int main(int argc, char** argv) {
  setenv("OMP_PROC_BIND", "spread", 0);
  setenv("OMP_PLACES", "threads", 0);
  Kokkos::ScopeGuard kokkos(argc, argv);
  int particles = 10000, calls = 20, repeat = 3;
  long steps = 200;
  std::string scene;
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string arg = argv[a];
    if (arg == "--particles") particles = std::stoi(argv[a + 1]);
    else if (arg == "--steps") steps = std::stol(argv[a + 1]);
    else if (arg == "--calls") calls = std::stoi(argv[a + 1]);
    else if (arg == "--scene") scene = argv[a + 1];
    else if (arg == "--repeat") repeat = std::stoi(argv[a + 1]);
  }
  std::printf("backend %s, %d thread(s)\n", Kokkos::DefaultExecutionSpace::name(),
              Kokkos::DefaultExecutionSpace().concurrency());
  if (!scene.empty()) return per_run(scene, repeat);
  per_call<2>(particles, steps, calls);
  per_call<3>(particles, steps, calls);
  return 0;
}
