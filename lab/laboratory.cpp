// The entry points of lab/laboratory.hpp: one run of a scene (packed, read or restarted from a
// checkpoint; its files checked before any step), and a series over one key.
#include "lab/laboratory.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <utility>

#include "core/errors.hpp"
#include "core/halo_hook.hpp"
#include "core/particles.hpp"
#include "io/checkpoint.hpp"
#include "io/xdmf.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/walls.hpp"
#include "lab/brazilian.hpp"
#include "lab/laboratory_test.hpp"
#include "lab/packing.hpp"
#include "lab/platen_servo.hpp"
#include "lab/recorder.hpp"
#include "lab/scene_check.hpp"
#include "lab/tables.hpp"

namespace fjdem {

namespace {

RunInfo run_info(const HaloMaker* halos) {
  RunInfo info;
  info.version = FJDEM_VERSION;
  info.backend = Kokkos::DefaultExecutionSpace::name();
  if (halos) info.backend += " x " + std::to_string(halos->ranks()) + " MPI ranks";
  info.threads = Kokkos::DefaultExecutionSpace().concurrency();
  return info;
}

// Keys that may differ between a run and its restart: they change no result.
bool free_at_restart(const std::string& key) {
  return key.rfind("checkpoint.", 0) == 0 || key.rfind("faults.", 0) == 0 || key == "output.file" ||
         key == "output.progress_interval";
}

std::string checkpoint_path(const Scene& scene, const std::string& output) {
  return scene.checkpoint.file.empty() ? default_checkpoint_path(output) : scene.checkpoint.file;
}

CheckpointSchedule checkpoint_schedule(const Scene& scene, const std::string& output) {
  CheckpointSchedule c;
  c.path = checkpoint_path(scene, output);
  c.scene_path = scene.source_name;
  c.interval_steps = scene.checkpoint.interval_steps;
  c.interval_seconds = 60.0 * scene.checkpoint.interval_minutes;
  return c;
}

// At least the bytes a run writes: the output (specimen, frames, table rows) and a checkpoint.
// Frames and rows are counted with the largest time step the particles allow (the real one is
// smaller), contacts with typical pairs per particle (docs/checkpoint.md).
template <int Dim>
std::pair<double, double> estimated_bytes(const Scene& scene, const RunOptions& options, std::size_t particles) {
  const auto& sp = scene.specimen;
  const double n = static_cast<double>(particles);
  const double pairs = n * (Dim == 2 ? 3.0 : 7.0);  // listed pairs per particle (touching and within the skin)
  const auto& fj = scene.flat_joint;
  const double elements = fj.enabled ? (Dim == 2 ? fj.elements : fj.rings * fj.sectors) : 0.0;
  constexpr int spin = kSpinDim<Dim>;
  const double checkpoint = n * (8.0 * (5 * Dim + 2 * spin + 4 + kMaxWalls * Dim) + 4) +
                            pairs * (8.0 * (3 * Dim + 2 * spin + 2) + 28 + elements * (20.0 + 8 * (Dim - 1)));
  const double r_min = 2.0 * sp.mean_radius / (1.0 + sp.radius_ratio);
  const double largest_dt = scene.time.safety * estimated_critical_dt<Dim>(scene, r_min);
  const bool loads = !options.pack_only && scene.loading.mode != "none";
  const double steps =
      loads ? scene.loading.max_axial_strain * sp.height / (2.0 * slowest_platen_speed(scene.loading) * largest_dt) : 0.0;
  const double frames = 2.0 + (scene.output.frame_interval > 0 ? steps / scene.output.frame_interval : 0.0);
  const double frame = n * 8.0 * (3 * Dim + spin + 2) + (fj.enabled ? 0.5 * pairs * 48.0 : 0.0);
  const double rows = steps / scene.output.sample_interval * 8.0 * time_series_columns().size();
  const double output = n * (Dim + 1) * 8.0 + frames * frame + rows + 65536.0;
  return {output, checkpoint};
}

// Before any step runs: the output and the checkpoint can be created where they go, and there
// is room for them (a checkpoint and its copy of the output need twice their size while the new
// ones replace the old).
template <int Dim>
void check_run_files(const Scene& scene, const RunOptions& options, const std::string& output,
                     std::size_t particles, bool restart) {
  const auto [output_bytes, checkpoint_bytes] = estimated_bytes<Dim>(scene, options, particles);
  const std::string key = options.output.empty() ? "output.file" : "--output";
  check_writable(key, output, restart ? 0 : static_cast<std::uint64_t>(output_bytes));
  if (!options.pack_only)
    check_writable("checkpoint.file", checkpoint_path(scene, output),
                   static_cast<std::uint64_t>(2.0 * (checkpoint_bytes + output_bytes)));
}

// The checkpoint a run goes on from, checked against the scene; sets the output to append to.
struct RestartPoint {
  std::unique_ptr<CheckpointReader> reader;
  // A run over several processes: this rank's particles, and on rank r > 0 its own file.
  std::vector<int> ids;
  std::unique_ptr<CheckpointReader> rank_reader;
  std::map<std::string, std::uint64_t> sizes;  // of the output's datasets at the checkpoint
  std::string output_created;
  long step = 0;
};

RestartPoint open_restart(const Scene& scene, const RunOptions& options, std::string& output) {
  namespace fs = std::filesystem;
  RestartPoint point;
  point.reader = std::make_unique<CheckpointReader>(options.restart);
  StateReader& r = *point.reader;
  {
    auto g = r.group("run");
    if (r.integer("dimension") != scene.dimension)
      r.fail("written by a " + std::to_string(r.integer("dimension")) + "D run, the scene is " +
             std::to_string(scene.dimension) + "D");
    const auto keys = r.strings("scene_keys"), values = r.strings("scene_values");
    std::map<std::string, std::string> saved;
    for (std::size_t k = 0; k < keys.size() && k < values.size(); ++k) saved[keys[k]] = values[k];
    for (const auto& [key, value] : resolved_parameters(scene)) {
      if (free_at_restart(key)) continue;
      auto it = saved.find(key);
      const std::string was = it == saved.end() ? std::string("not set (another fjdem version?)") : it->second;
      if (it == saved.end() || it->second != value)
        throw InputError("--restart \"" + options.restart + "\": the scene is not the one the checkpoint was taken with: " +
                         key + " = " + value + " here, " + was + " in the checkpoint (only checkpoint.*, faults.*, "
                         "output.file and output.progress_interval may change)");
    }
    // The output: --output when given, else where it lay beside the checkpoint, else where it was.
    if (options.output.empty()) {
      const fs::path beside = fs::absolute(options.restart).parent_path() / r.text("output");
      std::error_code ec;
      output = fs::exists(beside, ec) ? beside.lexically_normal().string() : r.text("output_absolute");
    }
    point.output_created = r.text("output_created");
    point.step = r.integer("step");
  }
  const HaloMaker* halos = options.halos;
  if (!r.has_group("halo")) {
    if (halos) r.fail("written by a run in one process: go on without mpirun");
  } else {
    auto g = r.group("halo");
    const auto ranks = r.integer("ranks");
    const std::string again = "go on with mpirun -np " + std::to_string(ranks) + " fjdem run ... --restart " + options.restart;
    if (!halos) r.fail("written by a run over " + std::to_string(ranks) + " processes: " + again);
    if (ranks != halos->ranks())
      r.fail("written by a run over " + std::to_string(ranks) + " processes, this one has " +
             std::to_string(halos->ranks()) + " (a restart on another count is not built yet): " + again);
    if (halos->rank() == 0) point.ids = r.vector<int>("ids");
  }
  if (halos && halos->rank() > 0) {
    point.rank_reader =
        std::make_unique<CheckpointReader>(rank_checkpoint_path(options.restart, point.step, halos->rank()));
    auto g = point.rank_reader->group("halo");
    point.ids = point.rank_reader->vector<int>("ids");
  }
  auto g = r.group("output");
  const auto names = r.strings("datasets");
  const auto entries = r.vector<std::uint64_t>("entries");
  if (names.size() != entries.size()) r.fail("/output/datasets and /output/entries differ in length");
  for (std::size_t k = 0; k < names.size(); ++k) point.sizes[names[k]] = entries[k];
  return point;
}

// The output put back as it was at the checkpoint, from the copy beside it: whatever a kill left
// in the output (torn metadata, a file marked open for writing) is not read.
void restore_output(const RunOptions& options, const std::string& output) {
  const std::string copy = output_copy_path(options.restart);
  if (!std::filesystem::is_regular_file(copy)) return;  // a checkpoint without one: the output is cut back as it is
  try {
    durable_copy(copy, output);
  } catch (const RuntimeError& e) {
    throw InputError("--restart \"" + options.restart + "\": " + e.what());
  }
  if (!options.quiet)
    std::fprintf(stderr, "fjdem: restart: the output \"%s\" is put back as it was at the checkpoint, from \"%s\"\n",
                 output.c_str(), copy.c_str());
}

// What a run over several processes cannot do yet (docs/scaling.md): refused before any step.
void check_over_ranks(const Scene& scene, const RunOptions& options) {
  auto refuse = [](const std::string& what, const std::string& allowed) {
    throw InputError(what + ": not yet in a run over several processes (mpirun; docs/scaling.md); allowed: " + allowed);
  };
  if (options.pack_only) refuse("fjdem pack", "fjdem run");
  if (scene.acoustic_emission.enabled) refuse("acoustic_emission.enabled = true", "false");
  if (scene.fabric.enabled) refuse("fabric.enabled = true", "false");
  if (scene.membrane.enabled) refuse("membrane.enabled = true", "false");
  if (scene.dic.enabled) refuse("dic.enabled = true", "false");
}

// The ranks' loads at the end of a run over several processes: ghosts and listed pairs (every
// rank calls it).
template <int Dim>
void summarise_ranks(const Simulation<Dim>& sim, RunSummary& summary) {
  HaloHook<Dim>* halo = sim.halo();
  if (!halo) return;
  const auto ghost = mirror_on_host(halo->ghosts());
  double load[2] = {0.0, static_cast<double>(sim.contacts().count)};  // ghosts, listed pairs
  for (std::size_t i = 0; i < ghost.extent(0); ++i) load[0] += ghost(i);
  auto& r = summary.ranks;
  r.count = halo->ranks();
  r.most_ghosts = halo->max_over_ranks(load[0]);
  r.most_pairs = halo->max_over_ranks(load[1]);
  halo->sum_over_ranks(load, 2);
  r.mean_ghosts = load[0] / r.count;
  r.mean_pairs = load[1] / r.count;
}

template <int Dim>
RunSummary run_dimension(const Scene& scene, const RunOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  const HaloMaker* halos = options.halos;
  const bool writes = !halos || halos->rank() == 0;  // rank 0 writes the files
  if (halos) check_over_ranks(scene, options);
  Progress progress(!options.quiet && writes, scene.output.progress_interval);
  RunSummary summary;
  summary.dimension = Dim;
  summary.mode = options.pack_only ? "pack" : scene.loading.mode;
  summary.confining_stress = scene.loading.mode == "triaxial" ? scene.loading.confining_stress : 0.0;
  summary.output_file = options.output.empty() ? scene.output.file : options.output;
  summary.porosity_target = scene.specimen.porosity;

  StopSignals stop_signals;  // SIGINT, SIGTERM: a checkpoint, then a clean stop (docs/checkpoint.md)
  const bool restart = !options.restart.empty();
  if (!restart) check_scene(scene);  // a restart's scene is the one its run checked
  RestartPoint restart_point;
  if (restart) {
    restart_point = open_restart(scene, options, summary.output_file);
    if (writes) restore_output(options, summary.output_file);
  }
  const CheckpointSchedule checkpoints = checkpoint_schedule(scene, summary.output_file);
  // The files are checked before any step: before packing, or once the specimen is read.
  const bool packs = !restart && scene.specimen.load_from.empty();
  if (packs) check_run_files<Dim>(scene, options, summary.output_file, draw_radii(scene).size(), false);
  // The specimen the run began with; the ranks that do not write read it from the output's copy
  // beside the checkpoint, which rank 0 may be copying back into the output meanwhile.
  const std::string copy = restart ? output_copy_path(options.restart) : std::string();
  const bool from_copy = restart && !writes && std::filesystem::is_regular_file(copy);
  SpecimenData specimen = restart ? read_specimen(from_copy ? copy : summary.output_file, "the output of --restart")
                          : packs ? pack_specimen<Dim>(scene, progress)
                                  : read_specimen(scene.specimen.load_from);
  if (!packs) check_run_files<Dim>(scene, options, summary.output_file, specimen.count(), restart);
  if (scene.loading.mode == "brazilian" && !options.pack_only && !restart) specimen = brazilian_disc(specimen);
  summary.particles = specimen.count();
  summary.porosity = specimen.porosity;
  summary.coordination = specimen.coordination;
  summary.locked_in_stress = specimen.locked_in_stress;
  summary.mean_overlap_ratio = specimen.mean_overlap_ratio;
  summary.floaters_removed = specimen.floaters_removed;

  LaboratoryTest<Dim> test(scene, specimen, progress, summary, halos, restart_point.ids);
  test.set_checkpoints(checkpoints);
  std::optional<OutputFile> out;
  std::optional<XdmfRecorder> xdmf;
  if (writes) {
    if (restart) out.emplace(summary.output_file, restart_point.sizes);
    else out.emplace(summary.output_file, scene, run_info(halos));
    if (restart && out->created() != restart_point.output_created)
      throw InputError("--restart \"" + options.restart + "\": the output \"" + summary.output_file +
                       "\" is not the file the checkpoint was taken with (created " + out->created() + ", not " +
                       restart_point.output_created + ")");
    out->write_specimen(specimen);
    define_laboratory_outputs<Dim>(*out, scene, specimen.count());
    out->start();
    xdmf.emplace(*out, Dim, specimen.count(), frame_fields<Dim>(), scene.flat_joint.enabled);
  }
  if (restart) {
    try {
      // Its state is checked as the run's would be.
      test.load_checkpoint(restart_point.rank_reader ? *restart_point.rank_reader : *restart_point.reader);
    } catch (const RuntimeError& e) {
      throw RuntimeError(std::string(e.what()) + "; the last checkpoint, \"" + options.restart +
                         "\", holds this state, so the run cannot go on from it");
    }
    if (writes) xdmf->resume(*out);  // the frames written before the checkpoint
    summary.restarted_from_step = restart_point.step;
  }
  test.run(!options.pack_only && scene.loading.mode != "none", out ? &*out : nullptr, xdmf ? &*xdmf : nullptr);
  summary.checkpoint_file = checkpoints.path;
  summary.checkpoint_bytes = test.last_checkpoint_bytes();
  summary.checkpoint_seconds = test.last_checkpoint_seconds();
  if (writes) {
    xdmf->update(*out);
    out->close();
    xdmf->write();
  }

  const auto& sim = test.simulation();
  summarise_ranks(sim, summary);
  const auto e = sim.energy();
  summary.energy_error = std::fabs(e.error()) / std::max({std::fabs(e.wall_work), e.stored(), 1e-300});
  summary.dt = sim.dt();
  summary.critical_dt = sim.critical_dt();
  summary.steps = sim.step_count();
  summary.simulated_time = sim.time();
  summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  if (summary.quasi_static_warnings > 0 && !options.quiet)
    std::fprintf(stderr,
                 "warning: the unbalanced-force ratio exceeded loading.quasi_static_limit = %g in %d samples "
                 "before the peak (max %.3g): %s for a quasi-static test (docs/accuracy.md, loading law)\n",
                 scene.loading.quasi_static_limit, summary.quasi_static_warnings, summary.max_unbalanced_ratio,
                 scene.loading.platen_control == "adaptive"
                     ? "lower loading.min_platen_speed or loading.target_unbalanced_ratio"
                     : "lower loading.platen_speed, or set loading.platen_control = \"adaptive\"");
  if (std::fabs(summary.porosity - summary.porosity_target) > 0.01 && !options.quiet)
    std::fprintf(stderr,
                 "warning: the packing jammed at porosity %.4f, not specimen.porosity = %.4f: a frictionless "
                 "packing cannot be denser than its jamming point at specimen.locked_in_stress\n",
                 summary.porosity, summary.porosity_target);
  return summary;
}

}  // namespace

RunSummary run_scene(const Scene& scene, const RunOptions& options) {
  return scene.dimension == 2 ? run_dimension<2>(scene, options) : run_dimension<3>(scene, options);
}

std::vector<RunSummary> run_series(const Scene& scene, const std::string& key, const std::vector<std::string>& values,
                                   const RunOptions& options) {
  namespace fs = std::filesystem;
  const fs::path base = options.output.empty() ? fs::path(scene.output.file) : fs::path(options.output);
  const std::string stem = (base.parent_path() / base.stem()).string();
  // Every run's scene is read and checked before the specimen is packed.
  for (const auto& value : values) check_scene(with_override(scene, key + "=" + value, "--series"));
  Scene first = scene;
  if (first.specimen.load_from.empty()) {
    // Pack once; every run of the series loads the same specimen.
    RunOptions pack = options;
    pack.pack_only = true;
    pack.output = stem + "_specimen.h5";
    run_scene(first, pack);
    first.specimen.load_from = pack.output;
  }
  std::vector<RunSummary> runs;
  for (size_t k = 0; k < values.size(); ++k) {
    const Scene one = with_override(with_override(scene, "specimen.load_from=\"" + first.specimen.load_from + "\"", "--series"),
                                    key + "=" + values[k], "--series");
    RunOptions run = options;
    run.output = stem + "_" + std::to_string(k + 1) + ".h5";
    runs.push_back(run_scene(one, run));
  }
  return runs;
}

}  // namespace fjdem
