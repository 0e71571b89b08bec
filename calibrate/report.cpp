#include "calibrate/report.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>

namespace fjdem::detail {

namespace {

// How a parameter and a target show in the terminal table.
struct Column {
  std::string name;
  double scale;
};

Column parameter_column(const std::string& key) {
  if (key == "material.effective_modulus") return {"E*[MPa]", 1e-6};
  if (key == "flat_joint.bonded_fraction") return {"phiB", 1};
  if (key == "flat_joint.tensile_strength") return {"sig_t[MPa]", 1e-6};
  if (key == "flat_joint.cohesion") return {"c[MPa]", 1e-6};
  if (key == "flat_joint.gap") return {"g0[um]", 1e6};
  if (key == "material.stiffness_ratio") return {"kappa", 1};
  return {key, 1};
}

Column target_column(const CalibrationTarget& t) {
  if (t.quantity == "ucs") return {"UCS[MPa]", 1e-6};
  if (t.quantity == "modulus") return {"E[MPa]", 1e-6};
  if (t.quantity == "initial_modulus") return {"E0[MPa]", 1e-6};
  if (t.quantity == "modulus_ratio") return {"E0/E", 1};
  if (t.quantity == "brazilian") return {"BTS[MPa]", 1e-6};
  if (t.quantity == "poisson_ratio") return {"nu", 1};
  return {"s1@" + t.label().substr(5) + "[MPa]", 1e-6};
}

}  // namespace

CalibrationReport::CalibrationReport(const CalibrationSpec& spec, const CalibrationSetup& setup, bool terminal)
    : spec_(spec), setup_(setup), terminal_(terminal), start_time_(std::chrono::steady_clock::now()) {}

// ---- Progress and the plan -----------------------------------------------------------------

double CalibrationReport::minutes() const {
  return (earlier_seconds_ + std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time_).count()) / 60.0;
}

void CalibrationReport::status(const std::string& what, int running) const {
  if (!terminal_) return;
  std::fprintf(stderr, "\r  %s: %d run(s) going, %.1f min so far   ", what.c_str(), running, minutes());
  std::fflush(stderr);
}

void CalibrationReport::clear_status() const {
  if (!terminal_) return;
  std::fprintf(stderr, "\r%80s\r", "");
  std::fflush(stderr);
}

void CalibrationReport::print_plan(int dimension, const std::vector<double>& start) const {
  std::printf("targets file %s is valid; base scene %s (%dD)\n", spec_.source_name.c_str(), setup_.scene_path.c_str(),
              dimension);
  std::printf("  tests per iteration:");
  for (const auto& t : setup_.tests) std::printf(" %s", t.name.c_str());
  std::printf("\n  prior d ln(target) / d ln(parameter), [main pair]:\n");
  const int n = static_cast<int>(spec_.free.size()), m = static_cast<int>(spec_.targets.size());
  std::vector<double> prior;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) prior.push_back(prior_sensitivity(spec_.targets[i], spec_.free[j].key, spec_.cohesion_ratio > 0));
  const auto pairs = main_targets(prior, m, n);
  std::printf("    %-16s", "");
  for (const auto& p : spec_.free) std::printf(" %12s", parameter_column(p.key).name.c_str());
  std::printf("\n");
  for (int i = 0; i < m; ++i) {
    std::printf("    %-16s", spec_.targets[i].label().c_str());
    for (int j = 0; j < n; ++j) {
      char cell[32];
      std::snprintf(cell, sizeof cell, pairs[j] == i ? "[%.2f]" : "%.2f", prior[i * n + j]);
      std::printf(" %12s", cell);
    }
    std::printf("\n");
  }
  for (int j = 0; j < n; ++j) {
    const FreeParameter& p = spec_.free[j];
    std::printf("  free %s in [%g, %g], start %g\n", p.key.c_str(), p.lower, p.upper, start[j]);
  }
}

// ---- The table and the log -----------------------------------------------------------------

void CalibrationReport::print_header() const {
  std::printf("calibrating %s: %zu target(s), %zu free parameter(s), update %s\n", setup_.scene_path.c_str(),
              spec_.targets.size(), spec_.free.size(), spec_.update.c_str());
  std::printf("  full specimen %s (%zu particles)", setup_.full_specimen.c_str(), setup_.full_particles);
  if (!setup_.small_specimen.empty())
    std::printf(", small specimen %s (%zu particles)", setup_.small_specimen.c_str(), setup_.small_particles);
  std::printf("\n  tests per iteration: ");
  for (const auto& t : setup_.tests) std::printf("%s ", t.name.c_str());
  if (spec_.seeds > 1)
    std::printf("x %d draws of the bonds (seed %ld..%ld), averaged ", spec_.seeds, setup_.base_seed,
                setup_.base_seed + spec_.seeds - 1);
  std::printf("(%d at a time, %d thread(s) each)\n", setup_.jobs, setup_.threads);
  if (spec_.gap_formula)
    std::printf("  g0 = eps0 L / ((n - 1)%s), eps0 %g, L %g m, n %.1f\n", setup_.element_bonding ? "" : "(1 - phi_B)",
                spec_.compaction_strain, setup_.axis_length, setup_.particles_along_axis);
  if (spec_.cohesion_ratio > 0) std::printf("  c = %g sigma_t\n", spec_.cohesion_ratio);
  if (spec_.difference_step > 0)
    std::printf("  first sensitivities measured by differences of %g in ln p\n", spec_.difference_step);
  if (!setup_.small_specimen.empty() && spec_.small_iterations > 0)
    std::printf("  space mapping: full specimen at the start, small steps toward targets x small / full\n");
  std::string line = "  it  stage ";
  char cell[64];
  for (const auto& p : spec_.free) {
    std::snprintf(cell, sizeof cell, " %11s", parameter_column(p.key).name.c_str());
    line += cell;
  }
  line += " |";
  for (const auto& t : spec_.targets) {
    std::snprintf(cell, sizeof cell, " %19s", target_column(t).name.c_str());
    line += cell;
  }
  line += " |     s  ok";
  std::printf("%s\n", line.c_str());
  std::fflush(stdout);
}

void CalibrationReport::open_log(const SceneValues& keys) const {
  std::ofstream log(setup_.log_file);
  log << "iteration,stage";
  for (const auto& [key, value] : keys) log << "," << key;
  for (const auto& t : spec_.targets) log << "," << t.label();
  for (const auto& t : spec_.targets) log << "," << t.label() << "_error";
  if (spec_.seeds > 1)
    for (const auto& t : spec_.targets) log << "," << t.label() << "_seed_spread";
  log << ",within_tolerance,seconds,runs\n";
}

void CalibrationReport::record(const CalibrationIteration& it, const SceneValues& values) const {
  std::string line;
  char cell[64];
  std::snprintf(cell, sizeof cell, "  %2d  %-5s ", it.index, it.stage.c_str());
  line += cell;
  for (std::size_t j = 0; j < spec_.free.size(); ++j) {
    std::snprintf(cell, sizeof cell, " %11.5g", rounded(it.parameters[j]) * parameter_column(spec_.free[j].key).scale);
    line += cell;
  }
  line += " |";
  for (std::size_t i = 0; i < spec_.targets.size(); ++i) {
    if (it.measured.empty()) {
      std::snprintf(cell, sizeof cell, " %19s", "failed");
    } else {
      std::snprintf(cell, sizeof cell, " %10.4g (%+5.1f%%)", it.measured[i] * target_column(spec_.targets[i]).scale,
                    100.0 * it.errors[i]);
    }
    line += cell;
  }
  std::snprintf(cell, sizeof cell, " | %5.0f  %s", it.seconds, it.within_tolerance ? "yes" : "no");
  line += cell;
  std::printf("%s\n", line.c_str());
  std::fflush(stdout);

  std::ofstream log(setup_.log_file, std::ios::app);
  log << it.index << "," << it.stage;
  for (const auto& [key, value] : values) log << "," << real_text(value);
  for (std::size_t i = 0; i < spec_.targets.size(); ++i) log << "," << (it.measured.empty() ? "nan" : real_text(it.measured[i]));
  for (std::size_t i = 0; i < spec_.targets.size(); ++i) log << "," << (it.measured.empty() ? "nan" : real_text(it.errors[i]));
  for (std::size_t i = 0; spec_.seeds > 1 && i < spec_.targets.size(); ++i)
    log << "," << (i < it.spread.size() ? real_text(it.spread[i]) : "nan");
  log << "," << (it.within_tolerance ? "true" : "false") << "," << real_text(std::round(it.seconds * 10) / 10) << ","
      << it.runs << "\n";
}

void CalibrationReport::print_mapping(const std::vector<double>& ratio) const {
  std::printf("  full / small:");
  for (std::size_t i = 0; i < ratio.size(); ++i) std::printf(" %s %.3f", spec_.targets[i].label().c_str(), ratio[i]);
  std::printf("; small targets:");
  for (std::size_t i = 0; i < ratio.size(); ++i)
    std::printf(" %.4g", spec_.targets[i].value / ratio[i] * target_column(spec_.targets[i]).scale);
  std::printf(" (within half the tolerance)\n");
  std::fflush(stdout);
}

// ---- The fragment --------------------------------------------------------------------------

void CalibrationReport::write_fragment(const CalibrationResult& result, const CalibrationIteration* verified) const {
  std::ofstream out(setup_.fragment_file);
  out << "# Calibrated by `fjdem calibrate " << spec_.source_name << "` on " << setup_.scene_path << ": "
      << (result.converged ? "every target within its tolerance" : "NOT converged (" + result.stop_reason + ")") << ", "
      << result.runs << " runs, " << real_text(std::round(result.minutes * 10) / 10) << " minutes.\n";
  if (verified) {
    out << "# Full specimen (" << setup_.full_particles << " particles), iteration " << verified->index << ":";
    for (std::size_t i = 0; i < spec_.targets.size(); ++i) {
      char cell[128];
      std::snprintf(cell, sizeof cell, " %s %.4g (target %.4g, %+.1f%%)", spec_.targets[i].label().c_str(),
                    verified->measured[i], spec_.targets[i].value, 100.0 * verified->errors[i]);
      out << (i ? ";" : "") << cell;
    }
    out << "\n";
  } else {
    out << "# Not verified on the full specimen.\n";
  }
  out << "# Use: fjdem run " << setup_.scene_path << " --set-file " << setup_.fragment_file << "\n";
  // The model the targets were met with: the calibrated keys, and the `set` keys that shape the
  // model (the specimen, its bonds, how E0 is measured). The instruments are left to the run.
  std::map<std::string, std::map<std::string, std::string>> tables;
  auto put = [&](const std::string& key, const std::string& value) {
    const auto dot = key.find('.');
    if (dot == std::string::npos) return;
    tables[key.substr(0, dot)][key.substr(dot + 1)] = value;
  };
  const std::set<std::string> instruments = {"acoustic_emission", "fabric", "dic", "output", "checkpoint"};
  for (const std::string& o : spec_.scene_overrides) {
    const auto eq = o.find('=');
    if (eq != std::string::npos && !instruments.count(o.substr(0, o.find('.')))) put(o.substr(0, eq), o.substr(eq + 1));
  }
  for (std::size_t k = 0; k < result.keys.size(); ++k) put(result.keys[k], real_text(result.values[k]));
  for (const auto& [table, keys] : tables) {
    out << "\n[" << table << "]\n";
    for (const auto& [key, value] : keys) out << key << " = " << value << "\n";
  }
}

}  // namespace fjdem::detail
