// The distributed time loop against the single process (issue 21; docs/scaling.md), run as
//   mpirun -np N fjdem_mpi_check SCENE STEPS [--set key=value ...] [--margin RADII] [--rate]
//       [--checkpoint-at STEP --checkpoint PREFIX [--stall SECONDS]] [--restart PREFIX]
// Every rank packs the scene's specimen (packing is deterministic), installs its flat joints and
// loads it between two platens closing at loading.platen_speed for STEPS steps, each rank on its
// part of the particles (core/halo_mpi.hpp). Rank 0 then runs the same steps in one process and
// compares: every particle's position, velocity and spin, the crack table and the platen force
// must be equal to the bit. Exit code 0 when they are, 1 when not, 2 for bad input.
// --checkpoint-at writes one checkpoint per rank (PREFIX.rankR.ckpt.h5) at that step and goes on;
// --restart goes on from them, so a run killed after its checkpoint can be compared whole
// (tests/mpi/kill_restart.sh). With --rate there is no comparison: the steps are timed (bench/mpi_scaling.sh), and the
// specimen may come from a file (specimen.load_from).
#include <mpi.h>

#include <Kokkos_Core.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <unistd.h>
#include <memory>
#include <string>
#include <thread>
#include <chrono>
#include <tuple>
#include <vector>

#include "core/errors.hpp"
#include "core/halo_mpi.hpp"
#include "core/simulation.hpp"
#include "core/transfer.hpp"
#include "io/checkpoint.hpp"
#include "io/output.hpp"
#include "io/scene.hpp"
#include "lab/laboratory_test.hpp"
#include "lab/packing.hpp"
#include "lab/progress.hpp"
#include "lab/specimen.hpp"

using namespace fjdem;

namespace {

// The laboratory's configuration with the skin given: the default follows the mean radius of
// the particles a simulation holds, which differs between ranks.
template <int Dim>
SimulationConfig config_for(const Scene& scene, const SpecimenData& specimen, const Particles<Dim>& all) {
  SimulationConfig config = laboratory_config<Dim>(scene, specimen);
  config.skin = kDefaultSkinRadii * mean_radius(all);
  // Not reduced over ranks yet (core/simulation.cpp): off in both runs.
  config.acoustic_emission = false;
  config.energy_error_limit = 0.0;
  config.kinetic_energy_factor = 0.0;
  return config;
}

// The two platens of the container, closing at `speed` each.
template <int Dim>
WallSet<Dim> platens(const Scene& scene, const SpecimenData& specimen) {
  WallSet<Dim> walls = container_walls<Dim>(scene.specimen.shape, specimen.width, specimen.depth, specimen.height,
                                            scene.walls.platen_friction, scene.walls.lateral_friction);
  walls.count = 2;  // bottom, top
  walls.wall[0].velocity[Dim - 1] = scene.loading.platen_speed;
  walls.wall[1].velocity[Dim - 1] = -scene.loading.platen_speed;
  return walls;
}

// x, v, omega of particles [0, count) in order, as doubles.
template <int Dim>
std::vector<double> state_rows(const Particles<Dim>& p, int count) {
  const auto x = mirror_on_host(p.x);
  const auto v = mirror_on_host(p.v);
  const auto omega = mirror_on_host(p.omega);
  std::vector<double> out;
  for (int i = 0; i < count; ++i) {
    for (int k = 0; k < Dim; ++k) out.push_back(x(i, k));
    for (int k = 0; k < Dim; ++k) out.push_back(v(i, k));
    for (int k = 0; k < kSpinDim<Dim>; ++k) out.push_back(omega(i, k));
  }
  return out;
}

using CrackKey = std::tuple<long, int, int, int, int>;  // step, first, second, element, type

struct Options {
  long steps = 0;
  double margin_radii = 0;  // extra ghost width in mean radii (core/halo_mpi.hpp)
  bool rate = false;
  long checkpoint_at = -1;  // write PREFIX.rankR.ckpt.h5 at this step
  std::string checkpoint, restart;  // prefixes
  double stall_seconds = 0;  // sleep after the checkpoint (a kill test's window)
};

std::string rank_file(const std::string& prefix, int rank) { return prefix + ".rank" + std::to_string(rank) + ".ckpt.h5"; }

template <int Dim>
int check(const Scene& scene, const Options& options, int rank, int ranks) {
  const long steps = options.steps;
  const bool rate = options.rate;
  Progress quiet(false, 1.0);
  const SpecimenData specimen =
      scene.specimen.load_from.empty() ? pack_specimen<Dim>(scene, quiet) : read_specimen(scene.specimen.load_from);
  const Particles<Dim> all = particles_from_specimen<Dim>(specimen, scene.material.density);
  const SimulationConfig config = config_for<Dim>(scene, specimen, all);
  const WallSet<Dim> walls = platens<Dim>(scene, specimen);
  const auto radius = mirror_on_host(all.radius);
  double largest = 0;
  for (int i = 0; i < all.count; ++i) largest = std::max(largest, radius(i));
  const double reach = 2 * largest + config.range + config.skin;
  const double margin = options.margin_radii * mean_radius(all);

  // The distributed run, from the start or from every rank's checkpoint.
  std::shared_ptr<MpiHalo<Dim>> halo;
  std::vector<Crack> cracks;
  std::unique_ptr<CheckpointReader> reader;
  if (!options.restart.empty()) {
    reader = std::make_unique<CheckpointReader>(rank_file(options.restart, rank));
    auto g = reader->group("halo");
    halo = std::make_shared<MpiHalo<Dim>>(MPI_COMM_WORLD, all, reach, margin, reader->template vector<int>("ids"));
    const auto rows = reader->template vector<long>("cracks");
    for (std::size_t k = 0; k + 4 < rows.size(); k += 5) {
      Crack c{};
      c.step = rows[k];
      c.first = static_cast<int>(rows[k + 1]);
      c.second = static_cast<int>(rows[k + 2]);
      c.element = static_cast<int>(rows[k + 3]);
      c.type = static_cast<int>(rows[k + 4]);
      cracks.push_back(c);
    }
  } else {
    halo = std::make_shared<MpiHalo<Dim>>(MPI_COMM_WORLD, all, reach, margin);
  }
  Simulation<Dim> sim(halo->local_particles(), walls, config, halo);
  if (!options.checkpoint.empty())  // for a test that kills one rank
    std::ofstream(options.checkpoint + ".rank" + std::to_string(rank) + ".pid") << getpid() << "\n";
  if (reader) {
    auto g = reader->group("simulation");
    sim.load_state(*reader);
    if (rank == 0) std::printf("restarted from step %ld\n", sim.step_count());
  } else if (config.flat_joints) {
    sim.install_flat_joints(joint_installation(scene, config.range));
  }
  MPI_Barrier(MPI_COMM_WORLD);
  const double start = MPI_Wtime(), communication_before = halo->communication_seconds();
  for (long s = sim.step_count(); s < steps; ++s) {
    sim.step();
    if ((s + 1) % 100 == 0 || s + 1 == steps)
      for (const Crack& c : sim.drain_cracks()) cracks.push_back(c);
    if (s + 1 == options.checkpoint_at) {
      // Each rank its own file: its particles' ids, its cracks so far and its time loop.
      for (const Crack& c : sim.drain_cracks()) cracks.push_back(c);
      CheckpointWriter w(rank_file(options.checkpoint, rank));
      {
        auto g = w.group("halo");
        w.vector("ids", halo->ids());
        std::vector<long> rows;
        for (const Crack& c : cracks) rows.insert(rows.end(), {c.step, c.first, c.second, c.element, c.type});
        w.vector("cracks", rows);
      }
      {
        auto g = w.group("simulation");
        sim.save_state(w);
      }
      w.commit();
      MPI_Barrier(MPI_COMM_WORLD);
      if (rank == 0) std::printf("checkpoint at step %ld: %s\n", s + 1, rank_file(options.checkpoint, 0).c_str());
      std::fflush(stdout);
      if (options.stall_seconds > 0)
        std::this_thread::sleep_for(std::chrono::duration<double>(options.stall_seconds));
    }
  }
  MPI_Barrier(MPI_COMM_WORLD);
  const double seconds = MPI_Wtime() - start;
  if (rate) {
    double communication = halo->communication_seconds() - communication_before, most = 0;
    MPI_Reduce(&communication, &most, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    int ghosts = halo->ghost_count(), ghost_sum = 0, ghost_most = 0;
    MPI_Reduce(&ghosts, &ghost_sum, 1, MPI_INT, MPI_SUM, 0, MPI_COMM_WORLD);
    MPI_Reduce(&ghosts, &ghost_most, 1, MPI_INT, MPI_MAX, 0, MPI_COMM_WORLD);
    if (rank == 0)
      std::printf("%dD, %d ranks: %d particles, ghosts %.1f %% of the owned (at most %d on a rank), %ld steps in %.2f s: "
                  "%.4g particle-steps/s, %.3g ms a step, exchange and wall sums %.1f %% (slowest rank)\n",
                  Dim, ranks, all.count, 100.0 * ghost_sum / all.count, ghost_most, steps, seconds,
                  static_cast<double>(all.count) * steps / seconds, 1e3 * seconds / steps, 100.0 * most / seconds);
    return 0;
  }
  const double platen_force = sim.wall_loads()[1].normal_force;
  const int rebuilds = sim.neighbors().rebuilds();
  // Collective queries: every rank asks.
  const EnergyBalance energy = sim.energy();
  const JointCounts joints = sim.joint_counts();
  const int touching = sim.touching_contacts();
  const double unbalanced = sim.unbalanced_force_ratio();

  // Owned rows in ascending id, rank after rank: the global order.
  const std::vector<double> mine = state_rows(sim.particles(), sim.particles().count);
  std::vector<double> owned_rows;
  {
    const auto ghost = mirror_on_host(halo->ghosts());
    constexpr int per = 2 * Dim + kSpinDim<Dim>;
    for (int i = 0; i < sim.particles().count; ++i)
      if (!ghost(i)) owned_rows.insert(owned_rows.end(), mine.begin() + i * per, mine.begin() + (i + 1) * per);
  }
  int count = static_cast<int>(owned_rows.size());
  std::vector<int> counts(ranks), offsets(ranks, 0);
  MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
  for (int r = 1; r < ranks; ++r) offsets[r] = offsets[r - 1] + counts[r - 1];
  std::vector<double> gathered(rank == 0 ? offsets.back() + counts.back() : 0);
  MPI_Gatherv(owned_rows.data(), count, MPI_DOUBLE, gathered.data(), counts.data(), offsets.data(), MPI_DOUBLE, 0,
              MPI_COMM_WORLD);
  std::vector<long> crack_rows;
  for (const Crack& c : cracks) crack_rows.insert(crack_rows.end(), {c.step, c.first, c.second, c.element, c.type});
  int crack_count = static_cast<int>(crack_rows.size());
  std::vector<int> crack_counts(ranks), crack_offsets(ranks, 0);
  MPI_Gather(&crack_count, 1, MPI_INT, crack_counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
  for (int r = 1; r < ranks; ++r) crack_offsets[r] = crack_offsets[r - 1] + crack_counts[r - 1];
  std::vector<long> all_cracks(rank == 0 ? crack_offsets.back() + crack_counts.back() : 0);
  MPI_Gatherv(crack_rows.data(), crack_count, MPI_LONG, all_cracks.data(), crack_counts.data(), crack_offsets.data(),
              MPI_LONG, 0, MPI_COMM_WORLD);
  int ghosts = halo->most_ghosts(), most_ghosts = 0;
  MPI_Reduce(&ghosts, &most_ghosts, 1, MPI_INT, MPI_MAX, 0, MPI_COMM_WORLD);
  long arrived = halo->arrivals(), arrivals = 0;
  MPI_Reduce(&arrived, &arrivals, 1, MPI_LONG, MPI_SUM, 0, MPI_COMM_WORLD);

  int result = 0;
  if (rank == 0) {
    // The single process: the same particles, walls, configuration and steps.
    Simulation<Dim> one(copy_of(all), walls, config);
    if (config.flat_joints) one.install_flat_joints(joint_installation(scene, config.range));
    std::vector<Crack> one_cracks;
    for (long s = 0; s < steps; ++s) {
      one.step();
      if ((s + 1) % 100 == 0 || s + 1 == steps)
        for (const Crack& c : one.drain_cracks()) one_cracks.push_back(c);
    }
    const std::vector<double> reference = state_rows(one.particles(), one.particles().count);
    long differing = 0;
    for (std::size_t k = 0; k < reference.size(); ++k)
      differing += k >= gathered.size() || std::memcmp(&reference[k], &gathered[k], sizeof(double)) != 0;
    std::vector<CrackKey> a, b;
    for (std::size_t k = 0; k + 4 < all_cracks.size(); k += 5)
      a.emplace_back(all_cracks[k], int(all_cracks[k + 1]), int(all_cracks[k + 2]), int(all_cracks[k + 3]),
                     int(all_cracks[k + 4]));
    for (const Crack& c : one_cracks) b.emplace_back(c.step, c.first, c.second, c.element, c.type);
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    const double one_force = one.wall_loads()[1].normal_force;
    const double force_difference = std::fabs(platen_force - one_force) / std::max(1e-300, std::fabs(one_force));
    // Energies and the unbalanced-force ratio are sums of terms of one sign, added in another
    // order (rank by rank): each order is within (n - 1) eps of the exact sum, n the terms
    // added, here at most the steps (cumulative tallies) plus the particles and contacts.
    const EnergyBalance one_energy = one.energy();
    const double terms = static_cast<double>(steps) + one.particles().count + one.contacts().count;
    const double bound = 2.0 * terms * 2.220446049250313e-16;
    const double ours[] = {energy.kinetic, energy.elastic, energy.damping, energy.slip_and_viscous,
                           energy.bond_breakage, energy.wall_work, unbalanced};
    const double theirs[] = {one_energy.kinetic, one_energy.elastic, one_energy.damping, one_energy.slip_and_viscous,
                             one_energy.bond_breakage, one_energy.wall_work, one.unbalanced_force_ratio()};
    double worst = 0;
    for (int k = 0; k < 7; ++k)
      if (theirs[k] != 0.0) worst = std::max(worst, std::fabs(ours[k] - theirs[k]) / std::fabs(theirs[k]));
    const JointCounts one_joints = one.joint_counts();
    const bool same_counts = joints.joints == one_joints.joints && joints.bonded_joints == one_joints.bonded_joints &&
                             joints.bonded_elements == one_joints.bonded_elements &&
                             touching == one.touching_contacts();
    const bool energies_close = worst <= bound;
    const bool same_state = differing == 0 && gathered.size() == reference.size();
    const bool same_cracks = a == b;
    // The wall sums are made from every rank's rows as one process makes them: to the bit.
    const bool force_close = std::memcmp(&platen_force, &one_force, sizeof(double)) == 0;
    std::printf("%dD, %d ranks: %d particles, at most %d ghosts on a rank, %ld steps, %d rebuilds (ghosts chosen again at "
                "each: %ld arrivals), %zu cracks\n",
                Dim, ranks, all.count, most_ghosts, steps, rebuilds, arrivals, b.size());
    std::printf("  x, v, omega of every particle equal to the single process's: %s (%ld of %zu values differ)\n",
                same_state ? "yes" : "NO", differing, reference.size());
    std::printf("  crack table equal: %s (%zu against %zu)\n", same_cracks ? "yes" : "NO", a.size(), b.size());
    std::printf("  top platen force %.17g against %.17g: relative difference %.3g (%s)\n", platen_force, one_force,
                force_difference, force_close ? "equal" : "NOT EQUAL");
    std::printf("  joints %d, bonded joints %d, bonded elements %ld, touching contacts %d: %s\n", joints.joints,
                joints.bonded_joints, joints.bonded_elements, touching, same_counts ? "equal" : "NOT EQUAL");
    std::printf("  kinetic, elastic, damping, slip, breakage, wall work, unbalanced ratio: largest relative "
                "difference %.3g, bound %.3g (%s)\n", worst, bound, energies_close ? "within" : "ABOVE");
    result = same_state && same_cracks && force_close && same_counts && energies_close && !b.empty() ? 0 : 1;
    if (b.empty()) std::printf("  no crack formed: run more steps\n");
  }
  MPI_Bcast(&result, 1, MPI_INT, 0, MPI_COMM_WORLD);
  return result;
}

}  // namespace

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0, ranks = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks);
  int code = 0;
  {
    Kokkos::ScopeGuard kokkos(argc, argv);
    try {
      if (argc < 3) throw InputError("usage: fjdem_mpi_check SCENE STEPS [--set key=value ...]");
      std::vector<std::string> overrides;
      Options options;
      options.steps = std::stol(argv[2]);
      for (int k = 3; k < argc; ++k) {
        const std::string option = argv[k];
        const bool more = k + 1 < argc;
        if (option == "--rate") options.rate = true;
        else if (option == "--set" && more) overrides.push_back(argv[++k]);
        else if (option == "--margin" && more) options.margin_radii = std::stod(argv[++k]);
        else if (option == "--checkpoint-at" && more) options.checkpoint_at = std::stol(argv[++k]);
        else if (option == "--checkpoint" && more) options.checkpoint = argv[++k];
        else if (option == "--restart" && more) options.restart = argv[++k];
        else if (option == "--stall" && more) options.stall_seconds = std::stod(argv[++k]);
        else
          throw InputError("unknown option " + option + "; allowed: --set key=value, --margin RADII, --rate, "
                           "--checkpoint-at STEP --checkpoint PREFIX [--stall SECONDS], --restart PREFIX");
      }
      if ((options.checkpoint_at > 0) != !options.checkpoint.empty())
        throw InputError("--checkpoint-at and --checkpoint go together");
      const Scene scene = load_scene(argv[1], overrides);
      code = scene.dimension == 2 ? check<2>(scene, options, rank, ranks) : check<3>(scene, options, rank, ranks);
    } catch (const InputError& e) {
      if (rank == 0) std::fprintf(stderr, "fjdem_mpi_check: error: %s\n", e.what());
      code = 2;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "fjdem_mpi_check: rank %d: %s\n", rank, e.what());
      MPI_Abort(MPI_COMM_WORLD, 1);
    }
  }
  MPI_Finalize();
  return code;
}
