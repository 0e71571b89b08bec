// The fjdem command line: parses, builds a run from the scene and runs it. No physics here.
#include <CLI/CLI.hpp>
#include <Kokkos_Core.hpp>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <chrono>
#include <iostream>
#include <sstream>
#include <thread>

#include "lab/ae_report.hpp"
#include "calibrate/calibration.hpp"
#include "io/checkpoint.hpp"
#include "core/errors.hpp"
#include "io/export.hpp"
#include "lab/laboratory.hpp"
#include "lab/packing.hpp"
#include "lab/scene_check.hpp"
#include "io/scene.hpp"
#ifdef FJDEM_WITH_MPI
#include "core/halo_mpi.hpp"
#else
#include "core/halo_hook.hpp"
#endif

namespace {

void print_check(const fjdem::Scene& scene) {
  fjdem::check_scene(scene);
  const auto radii = fjdem::draw_radii(scene);
  std::printf("scene %s is valid\n", scene.source_name.c_str());
  std::printf("  dimension %d, specimen %s, %zu particles, loading %s\n", scene.dimension,
              scene.specimen.shape.c_str(), radii.size(), scene.loading.mode.c_str());
  for (const auto& [key, value] : fjdem::resolved_parameters(scene)) std::printf("  %s = %s\n", key.c_str(), value.c_str());
}

std::string names_of(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

// A parse error as one line that names the word at fault and what is allowed there, not CLI11's
// generic text: an unknown command, an unknown option of the command, or what CLI11 says.
std::string command_line_error(CLI::App& app, const CLI::ParseError& e, int argc, char** argv) {
  int first = 1;
  while (first < argc && argv[first][0] == '-') ++first;  // --version, --help come before a command
  const std::string word = first < argc ? argv[first] : "";
  std::vector<std::string> commands;
  CLI::App* command = nullptr;
  for (CLI::App* c : app.get_subcommands([](CLI::App*) { return true; })) {
    commands.push_back(c->get_name());
    if (c->get_name() == word) command = c;
  }
  if (word.empty()) return "no command; allowed: " + names_of(commands) + " (fjdem --help)";
  if (!command) return "unknown command \"" + word + "\"; allowed: " + names_of(commands);
  std::vector<std::string> options;
  for (const CLI::Option* o : command->get_options())
    if (!o->get_lnames().empty()) options.push_back("--" + o->get_lnames().front());
  for (int k = first + 1; k < argc; ++k) {
    std::string arg = argv[k];
    const bool negative_number = arg.size() > 1 && (std::isdigit(static_cast<unsigned char>(arg[1])) || arg[1] == '.');
    if (arg.size() < 2 || arg[0] != '-' || negative_number) continue;
    arg = arg.substr(0, arg.find('='));
    if (!command->get_option_no_throw(arg))
      return "fjdem " + word + ": unknown option " + arg + "; allowed: " + names_of(options);
  }
  return "fjdem " + word + ": " + e.what() + " (fjdem " + word + " --help)";
}

}  // namespace

int main(int argc, char** argv) {
#ifdef FJDEM_WITH_MPI
  const fjdem::MpiLaunch launch(argc, argv);  // under mpirun: MPI, and the ranks' halos for fjdem run
  const int rank = launch.rank(), ranks = launch.ranks();
#else
  const int rank = 0;
  const char* size = std::getenv("OMPI_COMM_WORLD_SIZE");
  const int ranks = size && fjdem::launched_by_mpirun() ? std::atoi(size) : 1;
#endif
  CLI::App app{"fjdem: flat-joint discrete element model of rock (Kokkos)"};
  app.set_version_flag("--version", std::string("fjdem ") + FJDEM_VERSION);
  app.require_subcommand(1);

  std::string scene_path, output;
  std::vector<std::string> overrides, set_files;
  bool quiet = false;
  auto add_common = [&](CLI::App* cmd) {
    cmd->add_option("scene", scene_path, "scene file (TOML)")->required();
    cmd->add_option("--set", overrides, "override a scene key: --set loading.confining_stress=3e6");
    cmd->add_option("--set-file", set_files,
                    "override the scene keys of a TOML fragment (e.g. a calibration result), before any --set");
  };
  auto* run = app.add_subcommand("run", "pack (or load) the specimen and run the scene's test");
  add_common(run);
  run->add_option("--output,-o", output, "output HDF5 file (default: output.file of the scene)");
  run->add_flag("--quiet,-q", quiet, "no progress line, no warnings");
  std::string restart;
  run->add_option("--restart", restart,
                  "go on from a checkpoint, appending to the run's output (docs/checkpoint.md); the scene must be the same");
  std::string series;
  run->add_option("--series", series,
                  "run once per value, packing once, and fit Mohr-Coulomb: --series loading.confining_stress=1e6,3e6,5e6");
  auto* pack = app.add_subcommand("pack", "pack the specimen only and save it (reuse with specimen.load_from)");
  add_common(pack);
  pack->add_option("--output,-o", output, "output HDF5 file (default: output.file of the scene)");
  pack->add_flag("--quiet,-q", quiet, "no progress line");
  auto* check = app.add_subcommand("check", "validate the scene and print every resolved parameter");
  add_common(check);
  std::string ae_file;
  double ae_bin = 0;
  int ae_window = 0;
  auto* ae = app.add_subcommand("ae", "acoustic-emission statistics of a run (b-values, R-values, stages), CSV beside it");
  ae->add_option("file", ae_file, "output HDF5 file of a run made with acoustic_emission.enabled")->required();
  ae->add_option("--bin", ae_bin, "magnitude bin (default: the run's acoustic_emission.magnitude_bin)");
  ae->add_option("--window", ae_window, "events per sliding b-value window (default: the run's acoustic_emission.window_events)");
  std::string run_file;
  auto* export_csv = app.add_subcommand("export", "write every table of a run as RUN_<table>.csv beside it");
  export_csv->add_option("file", run_file, "output HDF5 file of a run")->required();
  std::string targets_path;
  auto* calibrate = app.add_subcommand("calibrate", "fit micro-parameters to laboratory targets (docs/calibration.md)");
  calibrate->add_option("targets", targets_path, "targets file (TOML)")->required();
  calibrate->add_flag("--quiet,-q", quiet, "no progress line");
  bool check_targets = false;
  calibrate->add_flag("--check", check_targets, "validate the targets file against its scene and print the plan; run nothing");
  bool resume_calibration = false;
  calibrate->add_flag("--resume", resume_calibration,
                      "go on with a stopped calibration: finished runs are read again, checkpointed ones restart");
  std::string start_fragment;
  calibrate->add_option("--start-from", start_fragment, "start the free parameters at a fragment's values (a previous result)");
  auto* report = app.add_subcommand("report", "draw the figures and summary of a run into RUN_report/ (Python)");
  report->add_option("file", run_file, "output HDF5 file of a run")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    std::fprintf(stderr, "fjdem: error: %s\n", command_line_error(app, e, argc, argv).c_str());
    return 2;
  }

  try {
    if (ranks > 1) {
#ifndef FJDEM_WITH_MPI
      throw fjdem::InputError("mpirun started " + std::to_string(ranks) + " processes, but this fjdem was built "
                              "without MPI: each would run the whole scene; build with -DFJDEM_ENABLE_MPI=ON");
#endif
      if (!run->parsed())
        throw fjdem::InputError("mpirun with " + std::to_string(ranks) + " ranks: only fjdem run runs over several "
                                "processes");
      if (!series.empty()) throw fjdem::InputError("--series under mpirun: not yet; allowed: one run");
    }
    if (ae->parsed()) {
      if (ae->count("--bin") && !(ae_bin > 0))
        throw fjdem::InputError("fjdem ae: --bin " + (std::ostringstream() << ae_bin).str() + ": must be a magnitude bin > 0");
      if (ae->count("--window") && ae_window < 1)
        throw fjdem::InputError("fjdem ae: --window " + std::to_string(ae_window) + ": must be an event count >= 1");
      std::cout << fjdem::ae_report(ae_file, ae_bin, ae_window) << std::flush;
      return 0;
    }
    if (export_csv->parsed()) {
      for (const auto& csv : fjdem::export_tables(run_file)) std::printf("%s\n", csv.c_str());
      return 0;
    }
    if (report->parsed()) return fjdem::run_report(run_file);
    if (calibrate->parsed()) {
      fjdem::CalibrateOptions calibration;
      calibration.quiet = quiet;
      calibration.check_only = check_targets;
      calibration.resume = resume_calibration;
      auto spec = fjdem::load_calibration(targets_path);
      if (!start_fragment.empty()) fjdem::start_from_fragment(spec, start_fragment);
      const auto result = fjdem::calibrate(spec, calibration);
      return result.converged || check_targets ? 0 : 1;
    }
    std::vector<std::string> fragment_then_set, sources;
    for (const auto& f : set_files)
      for (const auto& o : fjdem::fragment_overrides(f)) {
        fragment_then_set.push_back(o);
        sources.push_back("--set-file " + f);
      }
    fragment_then_set.insert(fragment_then_set.end(), overrides.begin(), overrides.end());
    sources.resize(fragment_then_set.size(), "--set");
    const fjdem::Scene scene = fjdem::load_scene(scene_path, fragment_then_set, sources);
    if (check->parsed()) {
      print_check(scene);
      return 0;
    }
    // Thread binding the OpenMP runtime asks for; a user's own setting wins.
    setenv("OMP_PROC_BIND", "spread", 0);
    setenv("OMP_PLACES", "threads", 0);
    Kokkos::ScopeGuard kokkos(argc, argv);
    fjdem::RunOptions options;
    options.output = output;
    options.quiet = quiet;
    options.pack_only = pack->parsed();
    options.restart = restart;
#ifdef FJDEM_WITH_MPI
    options.halos = launch.halos();
#endif
    if (rank != 0) options.quiet = true;  // rank 0 shows the progress and warnings
    if (!restart.empty() && !series.empty()) throw fjdem::InputError("--restart goes on with one run, not a --series");
    if (!series.empty()) {
      const auto eq = series.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == series.size())
        throw fjdem::InputError("--series \"" + series + "\": expected key=value1,value2,...");
      std::vector<std::string> values;
      std::stringstream list(series.substr(eq + 1));
      for (std::string v; std::getline(list, v, ',');) values.push_back(v);
      const auto runs = fjdem::run_series(scene, series.substr(0, eq), values, options);
      for (const auto& r : runs) std::cout << fjdem::format_summary(r) << "\n";
      std::cout << fjdem::format_series(runs) << std::flush;
      return 0;
    }
    const auto summary = fjdem::run_scene(scene, options);
    if (rank == 0) std::cout << fjdem::format_summary(summary) << std::flush;
    return 0;
  } catch (const fjdem::InputError& e) {
    // Every rank reads the same scene and options: each meets the same error, rank 0 says it.
    if (rank == 0) std::fprintf(stderr, "fjdem: error: %s\n", e.what());
    return 2;
  } catch (const fjdem::Interrupted& e) {
    if (rank == 0) std::fprintf(stderr, "fjdem: %s\n", e.what());  // every rank stopped at the same step
    return 128 + e.signal;  // the shell's convention: 130 for SIGINT, 143 for SIGTERM
  } catch (const fjdem::RuntimeError& e) {
    if (ranks == 1) {
      std::fprintf(stderr, "fjdem: run stopped: %s\n", e.what());
      return 2;
    }
#ifdef FJDEM_WITH_MPI
    // Not every rank need have met it: each says what it met, and the job is stopped. The other
    // ranks wait a moment, so that rank 0, if it met it too, has closed the output first.
    std::fprintf(stderr, "fjdem: rank %d: run stopped: %s\n", rank, e.what());
    if (rank != 0) std::this_thread::sleep_for(std::chrono::seconds(2));
    launch.abort(2);
#endif
    return 2;
  }
}
