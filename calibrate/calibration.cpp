// `fjdem calibrate`: the driver that ties the targets, the solver, the laboratory runs and the
// report together (docs/calibration.md).
#include "calibrate/calibration.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include "calibrate/jobs.hpp"
#include "calibrate/lab_tests.hpp"
#include "calibrate/report.hpp"
#include "core/errors.hpp"
#include "io/signals.hpp"
#include "io/output.hpp"
#include "io/scene.hpp"
#include "lab/scene_check.hpp"

namespace fjdem {

namespace fs = std::filesystem;

namespace {

using namespace detail;

// Wall-clock seconds spent, in all and on each evaluation, over every invocation of a resumed
// calibration: kept in <prefix>_runs/clock.txt (about once a second while runs go), so that the
// log and the summary give the time of the whole calibration, not of its last part.
struct CalibrationClock {
  std::map<int, double> evaluation;  // by iteration index

  // The seconds recorded before, in all (0 without a file).
  double read(const std::string& path) {
    std::ifstream in(path);
    std::string word;
    double total = 0;
    int index = 0;
    double seconds = 0;
    while (in >> word) {
      if (word == "total") in >> total;
      else if (word == "iteration" && in >> index >> seconds) evaluation[index] = seconds;
    }
    return total;
  }
  void write(const std::string& path, double total) const {
    const std::string tmp = path + ".tmp";
    {
      std::ofstream out(tmp, std::ios::trunc);
      out << "total " << real_text(total) << "\n";
      for (const auto& [index, seconds] : evaluation) out << "iteration " << index << " " << real_text(seconds) << "\n";
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);  // a clock that cannot be written costs only its figures
  }
};

class Calibration {
 public:
  Calibration(const CalibrationSpec& spec, const CalibrateOptions& options)
      : spec_(spec), options_(options), report_(spec, setup_, !options.quiet && isatty(2)) {
    executable_ = options.executable.empty() ? self_executable() : options.executable;
    const fs::path folder = fs::path(spec.source_name).parent_path();
    setup_.scene_path = (folder / spec.scene).lexically_normal().string();
    runs_dir_ = spec.output + "_runs";
    clock_file_ = runs_dir_ + "/clock.txt";
    setup_.log_file = spec.output + "_log.csv";
    setup_.fragment_file = spec.output + "_fragment.toml";
  }

  CalibrationResult run() {
    const Scene base = load_scene(setup_.scene_path, spec_.scene_overrides);
    dimension_ = base.dimension;
    setup_.element_bonding = base.flat_joint.bonding == "element";
    check_parameters(base);
    // Every input is checked before the first file or folder is made.
    const std::vector<Job> packs = plan_specimens(base);
    if (options_.check_only) return check_only(base);
    fs::create_directories(runs_dir_);
    if (options_.resume) report_.add_earlier_seconds(clock_.read(clock_file_));
    prepare_specimens(packs);
    setup_.tests = tests_for(spec_.targets);
    const int cores = std::max(1u, std::thread::hardware_concurrency());
    setup_.jobs = spec_.jobs > 0 ? spec_.jobs : std::min<int>(cores, static_cast<int>(setup_.tests.size()) * spec_.seeds);
    setup_.base_seed = static_cast<long>(base.seed);
    setup_.threads = spec_.threads_per_run > 0 ? spec_.threads_per_run : std::max(1, cores / setup_.jobs);
    report_.print_header();
    report_.open_log(scene_values(std::vector<double>(spec_.free.size(), 0.5)));

    SecantOptions options;
    const int n = static_cast<int>(spec_.free.size()), m = static_cast<int>(spec_.targets.size());
    std::vector<double> start(n), targets(m);
    for (int j = 0; j < n; ++j) {
      const auto& p = spec_.free[j];
      options.lower.push_back(p.lower);
      options.upper.push_back(p.upper);
      start[j] = std::isnan(p.start) ? std::min(p.upper, std::max(p.lower, base_value(p.key))) : p.start;
    }
    for (int i = 0; i < m; ++i) {
      targets[i] = spec_.targets[i].value;
      options.tolerance.push_back(spec_.targets[i].tolerance);
      for (int j = 0; j < n; ++j)
        options.prior.push_back(prior_sensitivity(spec_.targets[i], spec_.free[j].key, spec_.cohesion_ratio > 0));
    }
    options.broyden = spec_.update == "broyden";
    options.max_step_factor = spec_.max_step_factor;
    options.difference_step = spec_.difference_step;
    const auto budget = [this] { return budget_left(); };
    const auto show = [this](const CalibrationIteration& it) { report_.record(it, scene_values(it.parameters)); };
    const auto show_mapping = [this](const std::vector<double>& ratio) { report_.print_mapping(ratio); };

    // With a small specimen: space mapping (the full specimen at the start, the small one driven
    // to the targets scaled by full / small, then verified on the full one). Without: every step
    // on the full specimen.
    SecantState state;
    if (!setup_.small_specimen.empty() && spec_.small_iterations > 0) {
      reserve_verification_ = true;
      state = solve_mapped(model("small", setup_.small_specimen), model("full", setup_.full_specimen), start, targets,
                           options, spec_.small_iterations, spec_.full_iterations, show, budget, show_mapping);
    } else {
      options.max_evaluations = spec_.full_iterations;
      state = solve_secant(model("full", setup_.full_specimen), start, targets, options, show, budget);
    }
    const bool verified = std::any_of(state.history.begin(), state.history.end(),
                                      [](const CalibrationIteration& it) { return it.stage == "full" && !it.measured.empty(); });

    CalibrationResult result;
    result.converged = verified && state.converged;
    result.stop_reason = state.stop_reason;
    result.iterations = state.history;
    result.runs = runs_;
    result.minutes = report_.minutes();
    result.log_file = setup_.log_file;
    result.fragment_file = setup_.fragment_file;
    const std::vector<double> final_point = state.parameters.empty() ? start : state.parameters;
    for (const auto& [key, value] : scene_values(final_point)) {
      result.keys.push_back(key);
      result.values.push_back(value);
    }
    report_.write_fragment(result, verified ? best_full(state) : nullptr);
    std::printf("%s: %s; %d runs, %.1f minutes\n", result.converged ? "calibrated" : "not calibrated",
                result.stop_reason.c_str(), result.runs, result.minutes);
    std::printf("fragment: %s (fjdem run %s --set-file %s)\nlog: %s\n", setup_.fragment_file.c_str(),
                setup_.scene_path.c_str(), setup_.fragment_file.c_str(), setup_.log_file.c_str());
    return result;
  }

 private:
  // `fjdem calibrate --check`: the plan, no run.
  CalibrationResult check_only(const Scene& base) {
    setup_.tests = tests_for(spec_.targets);
    std::vector<double> start;
    for (const auto& p : spec_.free) start.push_back(std::isnan(p.start) ? base_value(p.key) : p.start);
    report_.print_plan(base.dimension, start);
    CalibrationResult result;
    result.stop_reason = "check only";
    return result;
  }

  std::string budget_left() const {
    // The budget checks of space mapping are all before small runs: each keeps one iteration's
    // runs for the verification on the full specimen that follows the small stage.
    const int per_evaluation = static_cast<int>(setup_.tests.size()) * spec_.seeds;
    const int reserve = reserve_verification_ ? per_evaluation : 0;
    if (runs_ + reserve + per_evaluation > spec_.max_runs) return "budget.runs spent";
    if (report_.minutes() >= spec_.max_minutes) return "budget.minutes spent";
    return "";
  }

  double base_value(const std::string& key) const {
    const Scene base = load_scene(setup_.scene_path, spec_.scene_overrides);
    for (const auto& [k, v] : resolved_parameters(base))
      if (k == key) return std::strtod(v.c_str(), nullptr);
    throw std::logic_error("calibrate: no scene key " + key);
  }

  // The bounds must be values the scene accepts; a bad one fails here, before any run.
  void check_parameters(const Scene& base) const {
    if (!base.flat_joint.enabled)
      for (const auto& p : spec_.free)
        if (p.key.rfind("flat_joint.", 0) == 0)
          throw InputError(spec_.source_name + ": free " + p.key + ": the base scene " + setup_.scene_path +
                           " has flat_joint.enabled = false");
    for (const auto& p : spec_.free)
      for (double v : {p.lower, p.upper}) {
        std::vector<std::string> overrides = spec_.scene_overrides;
        overrides.push_back(p.key + "=" + real_text(v));
        try {
          check_scene(load_scene(setup_.scene_path, overrides));
        } catch (const InputError& e) {
          throw InputError(spec_.source_name + ": free " + p.key + " bound " + real_text(v) +
                           " is not a value the scene accepts: " + e.what());
        }
      }
  }

  // Where the full and small specimens come from, checked: a given file must be a specimen, one
  // to pack must come from a scene that passes its checks. Returns the packs to run; writes nothing.
  std::vector<Job> plan_specimens(const Scene& base) {
    check_scene(base);
    const fs::path folder = fs::path(spec_.source_name).parent_path();
    auto given = [&](const std::string& path) { return (folder / path).lexically_normal().string(); };
    std::vector<Job> packs;
    if (!spec_.full_specimen.empty()) {
      setup_.full_specimen = given(spec_.full_specimen);
    } else if (!base.specimen.load_from.empty()) {
      setup_.full_specimen = base.specimen.load_from;
    } else {
      setup_.full_specimen = runs_dir_ + "/full_specimen.h5";
      packs.push_back(pack_job(setup_.full_specimen, {}));
    }
    if (!spec_.small_specimen.empty()) {
      setup_.small_specimen = given(spec_.small_specimen);
    } else if (spec_.small_width > 0) {
      setup_.small_specimen = runs_dir_ + "/small_specimen.h5";
      packs.push_back(pack_job(setup_.small_specimen, small_size()));
    }
    for (const std::string& f : {setup_.full_specimen, setup_.small_specimen}) {
      if (f.empty() || std::any_of(packs.begin(), packs.end(), [&](const Job& j) { return j.args[3] == f; })) continue;
      if (!fs::exists(f))
        throw InputError(spec_.source_name + ": specimen file " + f + " does not exist (make one with fjdem pack)");
      read_specimen(f, spec_.source_name + ": specimen file");
    }
    if (spec_.small_width > 0 && spec_.small_specimen.empty()) {
      std::vector<std::string> overrides = spec_.scene_overrides;
      for (const auto& o : small_size()) overrides.push_back(o);
      check_scene(load_scene(setup_.scene_path, overrides));
    }
    return packs;
  }

  // The overrides that make the base scene's specimen the small one.
  std::vector<std::string> small_size() const {
    return {"specimen.width=" + real_text(spec_.small_width), "specimen.height=" + real_text(spec_.small_height)};
  }

  // Packs what is missing (once, both at the same time) and counts particles along the axis.
  void prepare_specimens(std::vector<Job> packs) {
    if (options_.resume)
      packs.erase(std::remove_if(packs.begin(), packs.end(), [](const Job& j) { return finished_before(j); }), packs.end());
    if (!packs.empty()) {
      std::printf("packing %zu specimen(s) once: %s\n", packs.size(), packs.size() == 2 ? "full and small" : packs[0].args[3].c_str());
      std::fflush(stdout);
      for (auto& j : packs) j.threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / static_cast<int>(packs.size()));
      run_jobs(packs, executable_, static_cast<int>(packs.size()), false, [this](int running, int) {
        report_.status("packing", running);
        clock_.write(clock_file_, report_.minutes() * 60);
      });
      report_.clear_status();
      for (const auto& j : packs)
        if (j.exit_code != 0) throw RuntimeError("calibrate: packing failed, see " + j.log);
    }
    const SpecimenData full = read_specimen(setup_.full_specimen);
    setup_.full_particles = full.count();
    if (!setup_.small_specimen.empty()) setup_.small_particles = read_specimen(setup_.small_specimen).count();
    setup_.axis_length = full.height;
    setup_.particles_along_axis =
        spec_.particles_along_axis > 0
            ? spec_.particles_along_axis
            : particles_along_axis(full.dimension, full.radius, full.width, full.depth, full.height, full.shape);
  }

  Job pack_job(const std::string& file, const std::vector<std::string>& extra) const {
    Job j;
    j.args = {"pack", setup_.scene_path, "--output", file, "--quiet"};
    for (const auto& o : spec_.scene_overrides) j.args.insert(j.args.end(), {"--set", o});
    for (const auto& o : extra) j.args.insert(j.args.end(), {"--set", o});
    j.output = file;
    j.log = file + ".log";
    return j;
  }

  // Every scene key a point sets: the free parameters and what is tied to them.
  SceneValues scene_values(const std::vector<double>& point) const {
    SceneValues values;
    double tensile = NAN, bonded = NAN;
    for (std::size_t j = 0; j < spec_.free.size(); ++j) {
      const double v = rounded(point[j]);
      values.emplace_back(spec_.free[j].key, v);
      if (spec_.free[j].key == "flat_joint.tensile_strength") tensile = v;
      if (spec_.free[j].key == "flat_joint.bonded_fraction") bonded = v;
    }
    if (spec_.cohesion_ratio > 0) {
      if (std::isnan(tensile)) tensile = base_value("flat_joint.tensile_strength");
      values.emplace_back("flat_joint.cohesion", rounded(spec_.cohesion_ratio * tensile));
    }
    if (spec_.gap_formula) {
      if (std::isnan(bonded)) bonded = base_value("flat_joint.bonded_fraction");
      // Bonded per element, every joint of a chain carries load and closes its gapped elements
      // by g0: the (1 - phi_B) of the formula, the share of gapped joints, is then 1.
      values.emplace_back("flat_joint.gap", rounded(gap_from_compaction_strain(spec_.compaction_strain, setup_.axis_length,
                                                                                setup_.particles_along_axis,
                                                                                setup_.element_bonding ? 0.0 : bonded)));
    }
    return values;
  }

  CalibrationModel model(const std::string& stage, const std::string& specimen) {
    return [this, stage, specimen](const std::vector<double>& point, CalibrationIteration& it) {
      const auto t0 = std::chrono::steady_clock::now();
      it.stage = stage;
      std::vector<Job> jobs;  // test k, seed s at k * seeds + s
      const int seeds = spec_.seeds;
      for (const auto& test : setup_.tests) {
        for (int s = 0; s < seeds; ++s) {
          Job j;
          char stem[256];
          std::snprintf(stem, sizeof stem, "%s/it%02d_%s_%s", runs_dir_.c_str(), it.index, stage.c_str(), test.name.c_str());
          std::string name = stem;
          if (seeds > 1) name += "_seed" + std::to_string(setup_.base_seed + s);
          j.output = name + ".h5";
          j.checkpoint = name + ".ckpt.h5";  // the run's default: beside its output
          j.args = {"run", setup_.scene_path, "--output", j.output, "--quiet"};
          std::vector<std::string> overrides = spec_.scene_overrides;
          for (const auto& [key, value] : scene_values(point)) overrides.push_back(key + "=" + real_text(value));
          overrides.push_back("specimen.load_from=\"" + specimen + "\"");
          if (seeds > 1) overrides.push_back("seed=" + std::to_string(setup_.base_seed + s));  // a new draw of the bonds
          overrides.insert(overrides.end(), test.overrides.begin(), test.overrides.end());
          if (spec_.checkpoint_minutes > 0)
            overrides.push_back("checkpoint.interval_minutes=" + real_text(spec_.checkpoint_minutes));
          for (const auto& o : overrides) j.args.insert(j.args.end(), {"--set", o});
          j.log = name + ".log";
          j.threads = setup_.threads;
          jobs.push_back(j);
        }
      }
      const double earlier = clock_.evaluation[it.index];
      const auto seconds_so_far = [&] { return earlier + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
      run_jobs(jobs, executable_, setup_.jobs, options_.resume, [&](int running, int) {
        report_.status("iteration " + std::to_string(it.index) + " (" + stage + ")", running);
        clock_.evaluation[it.index] = seconds_so_far();
        clock_.write(clock_file_, report_.minutes() * 60);
      });
      report_.clear_status();
      runs_ += static_cast<int>(jobs.size());
      it.runs = static_cast<int>(jobs.size());
      it.seconds = clock_.evaluation[it.index] = seconds_so_far();
      clock_.write(clock_file_, report_.minutes() * 60);
      // Each target: the mean over the seeds, and their relative standard deviation.
      std::vector<double> measured;
      it.spread.clear();
      for (const auto& target : spec_.targets) {
        const std::string test = test_of(target);
        for (std::size_t k = 0; k < setup_.tests.size(); ++k) {
          if (setup_.tests[k].name != test) continue;
          double sum = 0, sum2 = 0;
          for (int s = 0; s < seeds; ++s) {
            const Job& job = jobs[k * seeds + s];
            const double v = job.exit_code == 0 ? measured_value(target, job.output) : NAN;
            if (!(v > 0)) {
              std::fprintf(stderr, "calibrate: %s gave no %s (exit code %d), see %s\n", test.c_str(), target.label().c_str(),
                           job.exit_code, job.log.c_str());
              return std::vector<double>{};
            }
            sum += v;
            sum2 += v * v;
          }
          const double mean = sum / seeds;
          measured.push_back(mean);
          it.spread.push_back(seeds > 1 ? std::sqrt(std::max(0.0, sum2 / seeds - mean * mean) * seeds / (seeds - 1)) / mean : 0.0);
        }
      }
      return measured;
    };
  }

  static const CalibrationIteration* best_full(const SecantState& state) {
    for (const auto& it : state.history)
      if (it.stage == "full" && it.parameters == state.parameters && !it.measured.empty()) return &it;
    return nullptr;
  }

  const CalibrationSpec& spec_;
  CalibrateOptions options_;
  CalibrationSetup setup_;
  CalibrationReport report_;
  std::string executable_, runs_dir_, clock_file_;
  CalibrationClock clock_;
  int dimension_ = 2, runs_ = 0;
  bool reserve_verification_ = false;
};

}  // namespace

CalibrationResult calibrate(const CalibrationSpec& spec, const CalibrateOptions& options) {
  const StopSignals signals;  // SIGINT / SIGTERM: passed on to the runs, which checkpoint (run_jobs)
  try {
    return Calibration(spec, options).run();
  } catch (const Interrupted& e) {
    throw Interrupted(std::string(e.what()) + "; go on with: fjdem calibrate " + spec.source_name + " --resume", e.signal);
  }
}

}  // namespace fjdem
