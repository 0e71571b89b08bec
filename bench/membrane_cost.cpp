// The cost of the FEM membrane (docs/membrane.md): a 3D cylinder of touching particles (a simple
// cubic lattice cut to a cylinder of height 2R, radius 0.5 mm +- 2 %, local damping 0.7) between
// two platens, held once by a rigid cylinder wall and once by the membrane at 0.1 MPa; steps per
// second of each, the membrane's share of the step time (its own fenced timers: FEM, facet
// contacts, gather and copies, rebuilds), and its host<->device copies per step.
//   fjdem_bench_membrane [--steps N] [--sizes N1,N2,...] [--bonded] [--interval K] [--json FILE]
#include <Kokkos_Core.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/simulation.hpp"
#include "lab/specimen.hpp"
#include "coupling/membrane_coupling.hpp"

namespace {

struct Result {
  int particles = 0, nodes = 0;
  long steps = 0;
  double wall_rate = 0, membrane_rate = 0;  // steps per second
  double membrane_share = 0;                // membrane seconds / step seconds, membrane run
  double copies_per_step = 0;               // uploads + downloads per step
  double rebuild_copies_per_step = 0;
  double fem_substeps = 0;                  // per coupling step
};

constexpr double kRadius = 0.5e-3, kSpacing = 1.98 * kRadius;

// Lattice sites inside the cylinder of radius R about (R, R), heights 0 .. 2R.
fjdem::Particles<3> cylinder_lattice(int target, double& R) {
  R = std::cbrt(target / (2.0 * fjdem::kPi)) * kSpacing;
  const int side = static_cast<int>(std::ceil(2 * R / kSpacing));
  std::vector<double> xs;
  for (int k = 0; k < side; ++k)
    for (int j = 0; j < side; ++j)
      for (int i = 0; i < side; ++i) {
        const double x = kRadius + kSpacing * i, y = kRadius + kSpacing * j, z = kRadius + kSpacing * k;
        if (std::hypot(x - R, y - R) > R - kRadius || z > 2 * R - kRadius) continue;
        xs.insert(xs.end(), {x, y, z});
      }
  const int n = static_cast<int>(xs.size() / 3);
  fjdem::Particles<3> p(n);
  auto x = Kokkos::create_mirror_view(p.x);
  auto v = Kokkos::create_mirror_view(p.v);
  auto radius = Kokkos::create_mirror_view(p.radius);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> spread(0.98, 1.0), speed(-1e-3, 1e-3);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) {
      x(i, k) = xs[3 * i + k];
      v(i, k) = speed(rng);
    }
    radius(i) = kRadius * spread(rng);
  }
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.v, v);
  Kokkos::deep_copy(p.radius, radius);
  fjdem::assign_mass(p, 2500.0);
  return p;
}

double seconds_of(fjdem::Simulation<3>& sim, long steps) {
  sim.run(20);  // warm-up: first allocations and list build
  fjdem::compat::fence("bench warm-up");
  const auto start = std::chrono::steady_clock::now();
  sim.run(steps);
  fjdem::compat::fence("bench");
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

Result measure(int target, long steps, bool bonded, int interval) {
  Result r;
  r.steps = steps;
  double R = 0;
  fjdem::SimulationConfig config;
  config.local_damping = 0.7;
  config.flat_joints = bonded;
  config.range = bonded ? 0.1 * kRadius : 0.0;
  auto make = [&](bool with_membrane) {
    auto p = cylinder_lattice(target, R);
    auto walls = fjdem::container_walls<3>("cylinder", 2 * R, 2 * R, 2 * R, 0.3, 0.3);
    if (with_membrane) walls.count = fjdem::kFirstLateralWall;
    auto sim = std::make_unique<fjdem::Simulation<3>>(p, walls, config);
    if (bonded) {
      fjdem::JointInstallation how;
      how.installation_gap = 0.1 * kRadius;
      sim->install_flat_joints(how);
    }
    return sim;
  };
  {
    auto sim = make(false);
    r.particles = sim->particles().count;
    r.wall_rate = steps / seconds_of(*sim, steps);
  }
  auto sim = make(true);
  fjdem::MembraneMaterial rubber;
  fjdem::MembraneCouplingConfig coupling;
  coupling.pressure = 1e5;
  coupling.friction = 0.3;
  coupling.interval = interval;
  const auto mesh = fjdem::lateral_membrane_mesh<3>("cylinder", 2 * R, 2 * R, 2 * R, 5 * kRadius);
  auto membrane = std::make_shared<fjdem::MembraneCoupling<3>>(fjdem::Membrane<3>(mesh, rubber), coupling);
  sim->attach_membrane(membrane);
  r.nodes = mesh.nodes();
  sim->run(20);
  const auto before = membrane->counters();
  fjdem::compat::fence("bench warm-up");
  const auto start = std::chrono::steady_clock::now();
  sim->run(steps);
  fjdem::compat::fence("bench");
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const auto& after = membrane->counters();
  r.membrane_rate = steps / seconds;
  r.membrane_share = (after.seconds() - before.seconds()) / seconds;
  r.copies_per_step = static_cast<double>(after.uploads + after.downloads - before.uploads - before.downloads) / steps;
  r.rebuild_copies_per_step = static_cast<double>(after.rebuild_copies - before.rebuild_copies) / steps;
  const long couplings = std::max<long>(1, after.coupling_steps - before.coupling_steps);
  r.fem_substeps = static_cast<double>(after.substeps - before.substeps) / couplings;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  setenv("OMP_PROC_BIND", "spread", 0);
  setenv("OMP_PLACES", "threads", 0);
  Kokkos::ScopeGuard kokkos(argc, argv);
  long steps = 200;
  int interval = 1;
  bool bonded = false;
  std::string json_path = "bench_membrane.json";
  std::vector<int> sizes = {10000, 50000};
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--steps" && a + 1 < argc) steps = std::stol(argv[++a]);
    else if (arg == "--interval" && a + 1 < argc) interval = std::stoi(argv[++a]);
    else if (arg == "--bonded") bonded = true;
    else if (arg == "--json" && a + 1 < argc) json_path = argv[++a];
    else if (arg == "--sizes" && a + 1 < argc) {
      sizes.clear();
      std::stringstream list(argv[++a]);
      for (std::string item; std::getline(list, item, ',');) sizes.push_back(std::stoi(item));
    }
  }
  const std::string backend = Kokkos::DefaultExecutionSpace::name();
  const int threads = Kokkos::DefaultExecutionSpace().concurrency();
  std::printf("backend %s, %d thread(s), %ld steps each, %s, coupling every %d step(s)\n", backend.c_str(), threads,
              steps, bonded ? "bonded" : "linear", interval);
  std::printf("%9s %6s %14s %18s %15s %14s %16s %12s\n", "particles", "nodes", "wall steps/s", "membrane steps/s",
              "membrane share", "copies/step", "rebuild copies/st", "FEM substeps");
  FILE* json = std::fopen(json_path.c_str(), "w");
  if (json)
    std::fprintf(json, "{\"backend\": \"%s\", \"threads\": %d, \"bonded\": %s, \"interval\": %d, \"results\": [",
                 backend.c_str(), threads, bonded ? "true" : "false", interval);
  for (size_t k = 0; k < sizes.size(); ++k) {
    const Result r = measure(sizes[k], steps, bonded, interval);
    std::printf("%9d %6d %14.4g %18.4g %15.3f %14.3f %16.4f %12.3g\n", r.particles, r.nodes, r.wall_rate,
                r.membrane_rate, r.membrane_share, r.copies_per_step, r.rebuild_copies_per_step, r.fem_substeps);
    if (json)
      std::fprintf(json,
                   "%s\n  {\"particles\": %d, \"nodes\": %d, \"steps\": %ld, \"wall_steps_per_second\": %.6g, "
                   "\"membrane_steps_per_second\": %.6g, \"membrane_share\": %.6g, \"copies_per_step\": %.6g, "
                   "\"rebuild_copies_per_step\": %.6g}",
                   k ? "," : "", r.particles, r.nodes, r.steps, r.wall_rate, r.membrane_rate, r.membrane_share,
                   r.copies_per_step, r.rebuild_copies_per_step);
  }
  if (json) {
    std::fprintf(json, "\n]}\n");
    std::fclose(json);
  }
  return 0;
}
