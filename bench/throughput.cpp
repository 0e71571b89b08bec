// Throughput of the unbonded engine: particle-steps per second for dense 2D and 3D packs of
// 1e4 and 1e5 particles, on whatever backend Kokkos was built with. Prints a table and writes
// a JSON copy (default bench_throughput.json; --json FILE).
//   fjdem_bench_throughput [--json FILE] [--steps N] [--sizes N1,N2,...]
#include <Kokkos_Core.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/simulation.hpp"
#include "core/specimen.hpp"

namespace {

struct Result {
  int dimension;
  int particles;
  long steps;
  double seconds;
  double contacts_per_particle;
};

// A simple-cubic lattice of touching particles with 2% radius spread and random velocities:
// every particle has 2 x Dim touching neighbours.
template <int Dim>
Result measure(int target, long steps) {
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
  fjdem::Simulation<Dim> sim(p, fjdem::container_walls<Dim>(Dim == 2 ? "rectangle" : "prism", size, size, size, 0.3, 0.3),
                             config);
  sim.run(20);  // warm-up: first allocations and list build
  fjdem::compat::fence("bench warm-up");
  const auto start = std::chrono::steady_clock::now();
  sim.run(steps);
  fjdem::compat::fence("bench");
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return {Dim, n, steps, seconds, sim.coordination()};
}

}  // namespace

int main(int argc, char** argv) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  std::string json_path = "bench_throughput.json";
  long steps = 200;
  std::vector<int> sizes = {10000, 100000};
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--json" && a + 1 < argc) json_path = argv[++a];
    else if (arg == "--steps" && a + 1 < argc) steps = std::stol(argv[++a]);
    else if (arg == "--sizes" && a + 1 < argc) {
      sizes.clear();
      std::stringstream list(argv[++a]);
      for (std::string item; std::getline(list, item, ',');) sizes.push_back(std::stoi(item));
    }
  }
  const std::string backend = Kokkos::DefaultExecutionSpace::name();
  const int threads = Kokkos::DefaultExecutionSpace().concurrency();
  std::vector<Result> results;
  for (int size : sizes) {
    results.push_back(measure<2>(size, steps));
    results.push_back(measure<3>(size, steps));
  }
  std::printf("backend %s, %d thread(s), unbonded linear contacts, %ld steps each\n", backend.c_str(), threads, steps);
  std::printf("%4s %9s %9s %10s %16s\n", "dim", "particles", "coord", "seconds", "particle-steps/s");
  FILE* json = std::fopen(json_path.c_str(), "w");
  if (json) std::fprintf(json, "{\"backend\": \"%s\", \"threads\": %d, \"results\": [", backend.c_str(), threads);
  for (size_t k = 0; k < results.size(); ++k) {
    const auto& r = results[k];
    const double rate = r.particles * static_cast<double>(r.steps) / r.seconds;
    std::printf("%4d %9d %9.2f %10.3f %16.4g\n", r.dimension, r.particles, r.contacts_per_particle, r.seconds, rate);
    if (json)
      std::fprintf(json, "%s\n  {\"dimension\": %d, \"particles\": %d, \"steps\": %ld, \"seconds\": %.6f, "
                   "\"particle_steps_per_second\": %.6g}", k ? "," : "", r.dimension, r.particles, r.steps, r.seconds, rate);
  }
  if (json) {
    std::fprintf(json, "\n]}\n");
    std::fclose(json);
    std::printf("JSON: %s\n", json_path.c_str());
  }
  return 0;
}
