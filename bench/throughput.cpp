// Throughput: particle-steps per second for dense 2D and 3D packs of 1e4 and 1e5 particles,
// unbonded (linear contacts) and bonded (flat joints, 8 elements, also joint-element-steps per
// second), on whatever backend Kokkos was built with. Prints a table and writes a JSON copy
// (default bench_throughput.json; --json FILE).
//   fjdem_bench_throughput [--json FILE] [--steps N] [--sizes N1,N2,...]
//       [--dims 2,3] [--contacts linear,bonded] [--phase-steps K] [--stream-mib M]
// --phase-steps K: K more steps with every kernel fenced and timed, split by phase (time loop
// phases, bench/phase_timer.hpp). --stream-mib M: the STREAM-copy bandwidth (arrays of M MiB) and,
// for bonded runs, the bytes the flat-joint kernel moves per joint-element step against it.
// With --ae SCENE it instead measures the cost of acoustic emission: the scene is packed once,
// then run to failure with acoustic_emission.enabled false and true, and the wall times compared.
//   fjdem_bench_throughput --ae scenes/tests/small_bonded_2d.toml [--repeat N]
// With --phases SCENE it splits the time of the scene's whole test by phase (the time loop's, and
// acoustic emission, membrane, output), the scene packed once first and the test run fenced:
//   fjdem_bench_throughput --phases scenes/tests/small_membrane_3d.toml [--set KEY=VALUE ...]
#include <Kokkos_Core.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bench/bandwidth.hpp"
#include "bench/packed_scene.hpp"
#include "bench/phase_timer.hpp"
#include "lab/laboratory.hpp"
#include "io/scene.hpp"
#include "core/simulation.hpp"
#include "core/transfer.hpp"
#include "lab/specimen.hpp"

namespace {

struct Result {
  int dimension;
  bool bonded;
  int particles;
  long steps;
  double seconds;
  double contacts_per_particle;
  long joint_elements;
  double joint_kernel_bytes = 0.0;  // per step, the least the flat-joint kernel moves
  long phase_steps = 0;             // steps timed by phase
  std::map<std::string, double> phase_seconds;
  double joint_kernel_seconds = 0.0;  // of the phase steps, in the flat-joint kernel
  fjdem::TransferCounts transfers;    // over the timed steps (core/transfer.hpp)
};

fjdem::TransferCounts transfers_since(const fjdem::TransferCounts& start) {
  const fjdem::TransferCounts& now = fjdem::transfer_counts();
  return {now.readbacks - start.readbacks, now.to_host - start.to_host, now.to_device - start.to_device};
}

// Read-backs and copies per step, one line.
void print_transfers(const char* what, const fjdem::TransferCounts& t, long steps) {
  const double n = static_cast<double>(std::max(1L, steps));
  std::printf("%s: %.3f read-backs, %.3f copies to the host, %.3f to the device per step (%ld steps)\n", what,
              t.readbacks / n, t.to_host / n, t.to_device / n, steps);
}

// Bytes the flat-joint kernel must move per step at the least, every array touched once: per
// element its state (read), gap and shear force (read, write), normal force (write); per contact
// its pair and joint flag (read), frame (3D, read, write), shear history and six result arrays
// (write); per particle x, v, omega, radius, mass (read).
template <int Dim>
double joint_kernel_bytes(const fjdem::Simulation<Dim>& sim) {
  constexpr int spin = fjdem::kSpinDim<Dim>;
  const double elements = static_cast<double>(sim.joints().state.extent(1));
  const double per_element = 4 + 2 * 8 + 8 + 2 * 8 * (Dim - 1);
  const double per_contact = 3 * 4 + (Dim == 3 ? 2 * 3 * 8 : 0) + 2 * Dim * 8 + 2 * spin * 8 + 2 * 8 + 4;
  const double per_particle = (2 * Dim + spin + 2) * 8;
  return sim.contacts().count * (per_contact + elements * per_element) + sim.particles().count * per_particle;
}

// A simple-cubic lattice of touching particles with 2% radius spread and random velocities:
// every particle has 2 x Dim touching neighbours.
template <int Dim>
Result measure(int target, long steps, bool bonded, long phase_steps) {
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
  config.flat_joints = bonded;
  config.range = bonded ? 0.1 * r : 0.0;
  fjdem::Simulation<Dim> sim(p, fjdem::container_walls<Dim>(Dim == 2 ? "rectangle" : "prism", size, size, size, 0.3, 0.3),
                             config);
  long joint_elements = 0;
  if (bonded) {
    fjdem::JointInstallation how;
    how.installation_gap = 0.1 * r;
    joint_elements = static_cast<long>(sim.install_flat_joints(how).joints) * config.joint_law.element_count(Dim);
  }
  sim.run(20);  // warm-up: first allocations and list build
  fjdem::compat::fence("bench warm-up");
  const fjdem::TransferCounts transfers_before = fjdem::transfer_counts();
  const auto start = std::chrono::steady_clock::now();
  sim.run(steps);
  fjdem::compat::fence("bench");
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const fjdem::TransferCounts transfers = transfers_since(transfers_before);
  Result result{Dim, bonded, n, steps, seconds, sim.coordination(), joint_elements};
  result.transfers = transfers;
  if (bonded) result.joint_kernel_bytes = joint_kernel_bytes(sim);
  if (phase_steps > 0) {
    fjdem::bench::PhaseTimer timer;
    timer.start();
    sim.run(phase_steps);
    timer.stop();
    result.phase_steps = phase_steps;
    result.phase_seconds = timer.phases();
    result.joint_kernel_seconds = timer.seconds_of("flat_joint_contacts");
  }
  return result;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> items;
  std::stringstream list(text);
  for (std::string item; std::getline(list, item, ',');) items.push_back(item);
  return items;
}

// Wall and processor time of the scene's test with acoustic emission off and on (same packed
// specimen); the best of `repeat` runs each. Processor time (all threads) is the steadier measure
// on a shared machine.
int measure_acoustic_emission(const std::string& scene_path, int repeat) {
  const std::string load_specimen = fjdem::bench::pack_once(scene_path, {}, "fjdem_bench_ae_specimen.h5");
  fjdem::RunOptions options;
  options.quiet = true;
  double seconds[2] = {1e300, 1e300}, cpu[2] = {1e300, 1e300};
  long steps[2] = {0, 0}, events = 0;
  for (int r = 0; r < repeat; ++r)
    for (int ae = 0; ae < 2; ++ae) {
      const fjdem::Scene one =
          fjdem::load_scene(scene_path, {load_specimen, std::string("acoustic_emission.enabled=") + (ae ? "true" : "false")});
      options.output = fjdem::bench::temporary_file("fjdem_bench_ae_" + std::to_string(ae) + ".h5");
      const std::clock_t start = std::clock();
      const auto summary = fjdem::run_scene(one, options);
      cpu[ae] = std::min(cpu[ae], static_cast<double>(std::clock() - start) / CLOCKS_PER_SEC);
      seconds[ae] = std::min(seconds[ae], summary.wall_seconds);
      steps[ae] = summary.steps;
      if (ae) events = summary.acoustic_emission.events;
    }
  std::printf("backend %s, %d thread(s); %s, best of %d\n", Kokkos::DefaultExecutionSpace::name(),
              Kokkos::DefaultExecutionSpace().concurrency(), scene_path.c_str(), repeat);
  std::printf("  without AE: %ld steps, wall %.3f s, processor %.3f s\n", steps[0], seconds[0], cpu[0]);
  std::printf("  with AE:    %ld steps, wall %.3f s, processor %.3f s, %ld events\n", steps[1], seconds[1], cpu[1], events);
  std::printf("  AE cost: %.3f x (wall), %.3f x (processor) the run without it\n", seconds[1] / seconds[0], cpu[1] / cpu[0]);
  return steps[0] == steps[1] ? 0 : 1;  // AE must not change the run
}

// The scene's test (packed once first, not timed) with every kernel fenced, its time split by
// phase (bench/phase_timer.hpp); prints ms per step and the share of each phase.
int measure_scene_phases(const std::string& scene_path, const std::vector<std::string>& overrides) {
  std::vector<std::string> run_overrides = overrides;
  run_overrides.push_back(fjdem::bench::pack_once(scene_path, overrides, "fjdem_bench_phases_specimen.h5"));
  fjdem::RunOptions options;
  options.quiet = true;
  options.output = fjdem::bench::temporary_file("fjdem_bench_phases.h5");
  const fjdem::Scene scene = fjdem::load_scene(scene_path, run_overrides);
  fjdem::bench::PhaseTimer timer;
  const fjdem::TransferCounts transfers_before = fjdem::transfer_counts();
  timer.start();
  const auto summary = fjdem::run_scene(scene, options);
  timer.stop();
  const fjdem::TransferCounts transfers = transfers_since(transfers_before);
  std::printf("backend %s, %d thread(s); %s", Kokkos::DefaultExecutionSpace::name(),
              Kokkos::DefaultExecutionSpace().concurrency(), scene_path.c_str());
  for (const auto& o : overrides) std::printf(" --set %s", o.c_str());
  std::printf("\n%zu particles, %ld steps, %.3f s fenced (the whole test after packing)\n", summary.particles,
              summary.steps, timer.wall_seconds());
  std::printf("phase ms-per-step share\n");
  for (const auto& [phase, seconds] : timer.phases())
    std::printf("%s|%.4f|%.1f\n", phase.c_str(), 1e3 * seconds / std::max(1L, summary.steps),
                100.0 * seconds / timer.wall_seconds());
  print_transfers("host<->device, the whole test", transfers, summary.steps);
  print_transfers("host<->device, the loading stage",
                  {summary.loading_readbacks, summary.loading_copies_to_host, summary.loading_copies_to_device},
                  summary.loading_steps);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // Thread binding the OpenMP runtime asks for; a user's own setting wins.
  setenv("OMP_PROC_BIND", "spread", 0);
  setenv("OMP_PLACES", "threads", 0);
  Kokkos::ScopeGuard kokkos(argc, argv);
  std::string json_path = "bench_throughput.json";
  long steps = 200;
  std::vector<int> sizes = {10000, 100000};
  std::string ae_scene, phases_scene;
  std::vector<std::string> overrides;  // --set, for --phases
  int repeat = 1;
  std::vector<int> dims = {2, 3};
  std::vector<bool> kinds = {false, true};  // bonded?
  long phase_steps = 0, stream_mib = 0;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--ae" && a + 1 < argc) ae_scene = argv[++a];
    else if (arg == "--phases" && a + 1 < argc) phases_scene = argv[++a];
    else if (arg == "--set" && a + 1 < argc) overrides.push_back(argv[++a]);
    else if (arg == "--repeat" && a + 1 < argc) repeat = std::stoi(argv[++a]);
    else if (arg == "--json" && a + 1 < argc) json_path = argv[++a];
    else if (arg == "--steps" && a + 1 < argc) steps = std::stol(argv[++a]);
    else if (arg == "--phase-steps" && a + 1 < argc) phase_steps = std::stol(argv[++a]);
    else if (arg == "--stream-mib" && a + 1 < argc) stream_mib = std::stol(argv[++a]);
    else if (arg == "--dims" && a + 1 < argc) {
      dims.clear();
      for (const auto& d : split_list(argv[++a])) dims.push_back(std::stoi(d));
    } else if (arg == "--contacts" && a + 1 < argc) {
      kinds.clear();
      for (const auto& kind : split_list(argv[++a])) kinds.push_back(kind == "bonded");
    }
    else if (arg == "--sizes" && a + 1 < argc) {
      sizes.clear();
      std::stringstream list(argv[++a]);
      for (std::string item; std::getline(list, item, ',');) sizes.push_back(std::stoi(item));
    }
  }
  if (!ae_scene.empty()) return measure_acoustic_emission(ae_scene, repeat);
  if (!phases_scene.empty()) return measure_scene_phases(phases_scene, overrides);
  const std::string backend = Kokkos::DefaultExecutionSpace::name();
  const int threads = Kokkos::DefaultExecutionSpace().concurrency();
  std::vector<Result> results;
  for (bool bonded : kinds)
    for (int size : sizes)
      for (int dim : dims)
        results.push_back(dim == 2 ? measure<2>(size, steps, bonded, phase_steps)
                                   : measure<3>(size, steps, bonded, phase_steps));
  // Measured after the runs, so that a failed allocation of the big runs is not its fault.
  const double stream = stream_mib > 0 ? fjdem::bench::copy_bandwidth(static_cast<std::size_t>(stream_mib) << 20) : 0.0;
  std::printf("backend %s, %d thread(s), %ld steps each\n", backend.c_str(), threads, steps);
  std::printf("%4s %8s %9s %7s %9s %16s %20s\n", "dim", "contacts", "particles", "coord", "seconds", "particle-steps/s",
              "joint-element-steps/s");
  FILE* json = std::fopen(json_path.c_str(), "w");
  if (json) std::fprintf(json, "{\"backend\": \"%s\", \"threads\": %d, \"results\": [", backend.c_str(), threads);
  for (size_t k = 0; k < results.size(); ++k) {
    const auto& r = results[k];
    const double rate = r.particles * static_cast<double>(r.steps) / r.seconds;
    const double element_rate = r.joint_elements * static_cast<double>(r.steps) / r.seconds;
    std::printf("%4d %8s %9d %7.2f %9.3f %16.4g %20.4g\n", r.dimension, r.bonded ? "bonded" : "linear", r.particles,
                r.contacts_per_particle, r.seconds, rate, element_rate);
    if (json)
      std::fprintf(json,
                   "%s\n  {\"dimension\": %d, \"bonded\": %s, \"particles\": %d, \"steps\": %ld, \"seconds\": %.6f, "
                   "\"particle_steps_per_second\": %.6g, \"joint_element_steps_per_second\": %.6g}",
                   k ? "," : "", r.dimension, r.bonded ? "true" : "false", r.particles, r.steps, r.seconds, rate,
                   element_rate);
  }
  for (const auto& r : results) {
    char what[96];
    std::snprintf(what, sizeof what, "host<->device, %dD %s %d", r.dimension, r.bonded ? "bonded" : "linear", r.particles);
    print_transfers(what, r.transfers, r.steps);
  }
  if (stream > 0.0) std::printf("memory bandwidth, STREAM copy of %ld MiB arrays: %.1f GB/s\n", stream_mib, stream / 1e9);
  for (const auto& r : results) {
    if (!r.bonded || (stream <= 0.0 && r.phase_steps == 0)) continue;
    const double step_seconds = r.seconds / r.steps;
    std::printf("%dD bonded, %d particles, %ld joint elements:\n", r.dimension, r.particles, r.joint_elements);
    std::printf("  flat-joint kernel moves >= %.1f bytes per joint-element step", r.joint_kernel_bytes / r.joint_elements);
    if (r.phase_steps > 0 && r.joint_kernel_seconds > 0.0) {
      const double achieved = r.joint_kernel_bytes * r.phase_steps / r.joint_kernel_seconds;
      std::printf(", at %.1f GB/s", achieved / 1e9);
      if (stream > 0.0) std::printf(" = %.0f %% of STREAM", 100.0 * achieved / stream);
    }
    std::printf("\n");
    if (stream > 0.0)
      std::printf("  whole step: %.1f bytes per joint-element step at STREAM bandwidth (its time x bandwidth)\n",
                  step_seconds * stream / r.joint_elements);
    if (r.phase_steps > 0) {
      std::printf("  time by phase over %ld fenced steps, ms per step:", r.phase_steps);
      for (const auto& [phase, seconds] : r.phase_seconds)
        std::printf(" %s %.3f;", phase.c_str(), 1e3 * seconds / r.phase_steps);
      std::printf("\n");
    }
  }
  if (json) {
    std::fprintf(json, "\n], \"stream_copy_bytes_per_second\": %.6g, \"details\": [", stream);
    bool first = true;
    for (const auto& r : results) {
      if (!r.bonded && r.phase_steps == 0) continue;
      std::fprintf(json, "%s\n  {\"dimension\": %d, \"bonded\": %s, \"particles\": %d, \"joint_kernel_bytes_per_step\": %.6g, "
                   "\"joint_kernel_seconds\": %.6g, \"phase_steps\": %ld, \"phase_seconds\": {",
                   first ? "" : ",", r.dimension, r.bonded ? "true" : "false", r.particles, r.joint_kernel_bytes,
                   r.joint_kernel_seconds, r.phase_steps);
      bool first_phase = true;
      for (const auto& [phase, seconds] : r.phase_seconds) {
        std::fprintf(json, "%s\"%s\": %.6g", first_phase ? "" : ", ", phase.c_str(), seconds);
        first_phase = false;
      }
      std::fprintf(json, "}}");
      first = false;
    }
    std::fprintf(json, "\n]}\n");
    std::fclose(json);
    std::printf("JSON: %s\n", json_path.c_str());
  }
  return 0;
}
