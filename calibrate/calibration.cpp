// Calibration: the targets file, the secant/Broyden solver and the DEM runs behind it
// (docs/calibration.md).
#include "calibrate/calibration.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <toml++/toml.h>

#include "core/errors.hpp"
#include "io/output.hpp"
#include "io/run_tables.hpp"
#include "io/scene.hpp"

namespace fjdem {

namespace fs = std::filesystem;

// ---- Names ---------------------------------------------------------------------------------

const std::vector<std::string>& target_quantities() {
  static const std::vector<std::string> names = {"ucs",  "modulus",   "initial_modulus", "modulus_ratio",
                                                 "peak", "brazilian", "poisson_ratio"};
  return names;
}

const std::vector<std::string>& calibration_parameter_keys() {
  static const std::vector<std::string> keys = {"material.effective_modulus", "flat_joint.bonded_fraction",
                                                "flat_joint.tensile_strength", "flat_joint.cohesion",
                                                "flat_joint.gap", "material.stiffness_ratio"};
  return keys;
}

std::string CalibrationTarget::label() const {
  if (quantity != "peak") return quantity;
  char buf[64];
  std::snprintf(buf, sizeof buf, "peak@%gMPa", confining_stress / 1e6);
  return buf;
}

namespace {

std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

// ---- Targets file --------------------------------------------------------------------------

// A value given in the file, as one line of text (numbers in their shortest %g form).
std::string node_text(const toml::node& node) {
  std::ostringstream os;
  if (auto* s = node.as_string()) return "\"" + s->get() + "\"";
  if (auto* f = node.as_floating_point()) {
    char buf[32];
    for (int digits = 6; digits <= 17; ++digits) {
      std::snprintf(buf, sizeof buf, "%.*g", digits, f->get());
      if (std::strtod(buf, nullptr) == f->get()) break;
    }
    return buf;
  }
  if (node.is_table()) return "{...}";
  node.visit([&os](const auto& n) { os << n; });
  return os.str();
}

class TargetsReader {
 public:
  TargetsReader(const std::string& text, const std::string& source_name) : source_(source_name) {
    try {
      root_ = toml::parse(text, std::string_view(source_name));
    } catch (const toml::parse_error& e) {
      throw InputError(source_name + ":" + std::to_string(e.source().begin.line) +
                       ": TOML syntax error: " + std::string(e.description()));
    }
  }

  CalibrationSpec read() {
    CalibrationSpec spec;
    spec.source_name = source_;
    check_names(root_, "", {"scene", "set", "targets", "free", "ties", "specimen", "budget", "method", "output"});
    spec.scene = string(root_, "scene", "scene", true);
    spec.scene_overrides = strings(root_, "set");
    read_targets(spec);
    read_free(spec);
    read_ties(spec);
    read_specimen(spec);
    read_budget(spec);
    return spec;
  }

 private:
  [[noreturn]] void fail(const std::string& key, const toml::node& node, const std::string& allowed) const {
    throw InputError(source_ + ":" + std::to_string(node.source().begin.line) + ": " + key + " = " +
                     node_text(node) + ": " + allowed);
  }

  [[noreturn]] void fail_missing(const std::string& key, const std::string& allowed) const {
    throw InputError(source_ + ": " + key + " is missing: " + allowed);
  }

  static std::string path(const std::string& prefix, const std::string& name) {
    return prefix.empty() ? name : prefix + "." + name;
  }

  // Unknown keys are errors, never ignored.
  void check_names(const toml::table& table, const std::string& prefix, const std::vector<std::string>& allowed) const {
    for (auto&& [k, node] : table) {
      const std::string name(k.str());
      if (!contains(allowed, name))
        fail(path(prefix, name), node, "unknown key; allowed" + (prefix.empty() ? "" : " in [" + prefix + "]") + ": " +
                                           joined(allowed));
    }
  }

  const toml::table* table(const toml::table& parent, const std::string& name, const std::string& prefix) const {
    const toml::node* node = parent.get(name);
    if (!node) return nullptr;
    if (!node->is_table()) fail(path(prefix, name), *node, "must be a table [" + path(prefix, name) + "]");
    return node->as_table();
  }

  // A number in the given range; `what` says the range in words ("a number > 0 (Pa)").
  double number(const toml::table& t, const std::string& key, const std::string& full_key, double fallback,
                bool (*ok)(double), const std::string& what) const {
    const toml::node* node = t.get(key);
    return node ? number(node, full_key, ok, what) : fallback;
  }

  double number(const toml::node* node, const std::string& full_key, bool (*ok)(double), const std::string& what) const {
    double v = 0;
    if (auto* f = node->as_floating_point()) {
      v = f->get();
    } else if (auto* i = node->as_integer()) {
      v = static_cast<double>(i->get());
    } else {
      fail(full_key, *node, "must be " + what);
    }
    if (!std::isfinite(v) || !ok(v)) fail(full_key, *node, "must be " + what);
    return v;
  }

  int integer(const toml::table& t, const std::string& key, const std::string& full_key, int fallback, int lowest) const {
    const toml::node* node = t.get(key);
    if (!node) return fallback;
    auto* i = node->as_integer();
    if (!i || i->get() < lowest || i->get() > 1000000)
      fail(full_key, *node, "must be an integer in [" + std::to_string(lowest) + ", 1000000]");
    return static_cast<int>(i->get());
  }

  std::string string(const toml::table& t, const std::string& key, const std::string& full_key, bool required,
                     const std::vector<std::string>& choices = {}) const {
    const toml::node* node = t.get(key);
    const std::string allowed = choices.empty() ? "a non-empty string" : "one of " + joined(choices);
    if (!node) {
      if (required) fail_missing(full_key, "must be " + allowed);
      return "";
    }
    auto* s = node->as_string();
    if (!s || s->get().empty() || (!choices.empty() && !contains(choices, s->get()))) fail(full_key, *node, "must be " + allowed);
    return s->get();
  }

  bool boolean(const toml::table& t, const std::string& key, const std::string& full_key, bool fallback) const {
    const toml::node* node = t.get(key);
    if (!node) return fallback;
    if (!node->is_boolean()) fail(full_key, *node, "must be true or false");
    return node->as_boolean()->get();
  }

  std::vector<std::string> strings(const toml::table& t, const std::string& key) const {
    const toml::node* node = t.get(key);
    std::vector<std::string> out;
    if (!node) return out;
    auto* a = node->as_array();
    if (!a) fail(key, *node, "must be an array of \"key=value\" strings");
    for (const auto& item : *a) {
      auto* s = item.as_string();
      if (!s || s->get().find('=') == std::string::npos) fail(key, item, "must be an array of \"key=value\" strings");
      out.push_back(s->get());
    }
    return out;
  }

  // ---- [targets] ----

  // Allowed value range of each quantity, in words and as a test.
  static bool positive(double v) { return v > 0; }
  static bool fraction(double v) { return v > 0 && v < 1; }
  static bool fraction_closed(double v) { return v > 0 && v <= 1; }
  static bool non_negative(double v) { return v >= 0; }
  static bool above_one(double v) { return v > 1; }
  static bool difference(double v) { return v >= 0 && v <= 0.3; }

  void read_target(CalibrationSpec& spec, const std::string& quantity, const toml::node& node, double tolerance,
                   const std::string& key) {
    bool (*ok)(double) = positive;
    std::string what = "a number > 0 (Pa)";
    if (quantity == "modulus_ratio") {
      ok = fraction_closed;
      what = "a number in (0, 1] (E0 / E)";
    } else if (quantity == "poisson_ratio") {
      ok = fraction;
      what = "a number in (0, 1)";
    }
    CalibrationTarget target;
    target.quantity = quantity;
    target.tolerance = tolerance;
    if (node.is_table()) {
      const toml::table& t = *node.as_table();
      const std::vector<std::string> allowed = quantity == "peak" ? std::vector<std::string>{"value", "tolerance", "confining_stress"}
                                                                  : std::vector<std::string>{"value", "tolerance"};
      check_names(t, key, allowed);
      if (!t.get("value")) fail_missing(key + ".value", "must be " + what);
      target.value = number(t, "value", key + ".value", 0, ok, what);
      target.tolerance = number(t, "tolerance", key + ".tolerance", tolerance, fraction, "a number in (0, 1) (relative)");
      if (quantity == "peak") {
        if (!t.get("confining_stress")) fail_missing(key + ".confining_stress", "must be a number > 0 (Pa)");
        target.confining_stress = number(t, "confining_stress", key + ".confining_stress", 0, positive, "a number > 0 (Pa)");
        if (target.value <= target.confining_stress)
          fail(key + ".value", *t.get("value"), "must exceed the confining stress (sigma1 > sigma3 at the peak)");
      }
    } else {
      if (quantity == "peak") fail(key, node, "must be a table {confining_stress = ..., value = ...} or an array of them");
      target.value = number(&node, key, ok, what);
    }
    spec.targets.push_back(target);
  }

  void read_targets(CalibrationSpec& spec) {
    const toml::table* t = table(root_, "targets", "");
    if (!t || t->empty()) fail_missing("[targets]", "give at least one of " + joined(target_quantities()));
    std::vector<std::string> allowed = target_quantities();
    allowed.push_back("tolerance");
    check_names(*t, "targets", allowed);
    const double tolerance = number(*t, "tolerance", "targets.tolerance", 0.05, fraction, "a number in (0, 1) (relative)");
    for (const auto& quantity : target_quantities()) {
      const toml::node* node = t->get(quantity);
      if (!node) continue;
      const std::string key = "targets." + quantity;
      if (quantity == "peak" && node->is_array()) {
        int k = 0;
        for (const auto& item : *node->as_array()) read_target(spec, quantity, item, tolerance, key + "[" + std::to_string(k++) + "]");
      } else {
        read_target(spec, quantity, *node, tolerance, key);
      }
    }
    if (spec.targets.empty()) fail_missing("[targets]", "give at least one of " + joined(target_quantities()));
    if (t->get("initial_modulus") && t->get("modulus_ratio"))
      fail("targets.modulus_ratio", *t->get("modulus_ratio"),
           "give either initial_modulus (E0) or modulus_ratio (E0 / E), not both (targets.initial_modulus is given)");
    std::set<double> confinements;
    for (const auto& target : spec.targets)
      if (target.quantity == "peak" && !confinements.insert(target.confining_stress).second)
        fail_missing("targets.peak", "two peaks at the same confining stress " + std::to_string(target.confining_stress) + " Pa");
  }

  // ---- [[free]] ----

  void read_free(CalibrationSpec& spec) {
    const toml::node* node = root_.get("free");
    if (!node) fail_missing("[[free]]", "name at least one free micro-parameter: " + joined(calibration_parameter_keys()));
    auto* list = node->as_array();
    if (!list || list->empty()) fail("free", *node, "must be an array of tables [[free]] with key, min, max");
    for (std::size_t k = 0; k < list->size(); ++k) {
      const std::string where = "free[" + std::to_string(k) + "]";
      auto* t = list->get(k)->as_table();
      if (!t) fail(where, *list->get(k), "must be a table with key, min, max (and start)");
      check_names(*t, where, {"key", "min", "max", "start"});
      FreeParameter p;
      p.key = string(*t, "key", where + ".key", true, calibration_parameter_keys());
      for (const auto& other : spec.free)
        if (other.key == p.key) fail(where + ".key", *t->get("key"), "is free twice");
      const bool is_fraction = p.key == "flat_joint.bonded_fraction";
      const std::string range = is_fraction ? "a number in (0, 1]" : "a number > 0";
      if (!t->get("min")) fail_missing(where + ".min", "must be " + range + " (the solver works on logarithms)");
      if (!t->get("max")) fail_missing(where + ".max", "must be " + range);
      p.lower = number(*t, "min", where + ".min", 0, is_fraction ? fraction_closed : positive,
                       range + " (the solver works on logarithms)");
      p.upper = number(*t, "max", where + ".max", 0, is_fraction ? fraction_closed : positive, range);
      if (!(p.upper > p.lower))
        fail(where + ".max", *t->get("max"), "must be greater than " + where + ".min = " + node_text(*t->get("min")));
      if (t->get("start")) {
        p.start = number(*t, "start", where + ".start", 0, positive, "a number > 0");
        if (p.start < p.lower || p.start > p.upper)
          fail(where + ".start", *t->get("start"),
               "must lie within [min, max] = [" + node_text(*t->get("min")) + ", " + node_text(*t->get("max")) + "]");
      }
      spec.free.push_back(p);
    }
  }

  bool is_free(const CalibrationSpec& spec, const std::string& key) const {
    for (const auto& p : spec.free)
      if (p.key == key) return true;
    return false;
  }

  // ---- [ties], [specimen], [budget], [method], [output] ----

  void read_ties(CalibrationSpec& spec) {
    const toml::table* t = table(root_, "ties", "");
    if (!t) return;
    check_names(*t, "ties", {"cohesion_ratio", "gap_formula", "compaction_strain", "particles_along_axis"});
    spec.cohesion_ratio = number(*t, "cohesion_ratio", "ties.cohesion_ratio", 0, positive, "a number > 0 (c / sigma_t)");
    if (spec.cohesion_ratio > 0 && is_free(spec, "flat_joint.cohesion"))
      fail("ties.cohesion_ratio", *t->get("cohesion_ratio"),
           "ties flat_joint.cohesion to flat_joint.tensile_strength, but flat_joint.cohesion is free; drop one");
    spec.gap_formula = boolean(*t, "gap_formula", "ties.gap_formula", false);
    if (spec.gap_formula && is_free(spec, "flat_joint.gap"))
      fail("ties.gap_formula", *t->get("gap_formula"), "ties flat_joint.gap to the g0 formula, but flat_joint.gap is free; drop one");
    spec.compaction_strain = number(*t, "compaction_strain", "ties.compaction_strain", spec.compaction_strain, fraction,
                                    "a number in (0, 1) (eps0)");
    spec.particles_along_axis = number(*t, "particles_along_axis", "ties.particles_along_axis", 0,
                                       [](double v) { return v == 0 || v > 1; }, "0 (count on the packing) or a number > 1");
  }

  void read_specimen(CalibrationSpec& spec) {
    const toml::table* t = table(root_, "specimen", "");
    if (!t) return;
    check_names(*t, "specimen", {"full", "small", "small_width", "small_height"});
    spec.full_specimen = string(*t, "full", "specimen.full", false);
    spec.small_specimen = string(*t, "small", "specimen.small", false);
    spec.small_width = number(*t, "small_width", "specimen.small_width", 0, non_negative, "a number >= 0 (m; 0: no small stage)");
    spec.small_height = number(*t, "small_height", "specimen.small_height", 0, non_negative, "a number >= 0 (m; 0: no small stage)");
    if ((spec.small_width > 0) != (spec.small_height > 0))
      fail(spec.small_width > 0 ? "specimen.small_height" : "specimen.small_width",
           *t->get(spec.small_width > 0 ? "small_width" : "small_height"),
           "give both specimen.small_width and specimen.small_height (or neither)");
    if (!spec.small_specimen.empty() && spec.small_width > 0)
      fail("specimen.small", *t->get("small"), "give either a packed small specimen or its size, not both");
  }

  void read_budget(CalibrationSpec& spec) {
    if (const toml::table* t = table(root_, "budget", "")) {
      check_names(*t, "budget", {"runs", "minutes"});
      spec.max_runs = integer(*t, "runs", "budget.runs", spec.max_runs, 1);
      spec.max_minutes = number(*t, "minutes", "budget.minutes", spec.max_minutes, positive, "a number > 0 (minutes)");
    }
    if (const toml::table* t = table(root_, "method", "")) {
      check_names(*t, "method", {"small_iterations", "full_iterations", "update", "max_step_factor", "difference_step",
                                 "seeds", "jobs", "threads_per_run"});
      spec.small_iterations = integer(*t, "small_iterations", "method.small_iterations", spec.small_iterations, 0);
      spec.full_iterations = integer(*t, "full_iterations", "method.full_iterations", spec.full_iterations, 1);
      const std::string update = string(*t, "update", "method.update", false, {"broyden", "secant"});
      if (!update.empty()) spec.update = update;
      spec.max_step_factor = number(*t, "max_step_factor", "method.max_step_factor", spec.max_step_factor, above_one, "a number > 1");
      spec.difference_step = number(*t, "difference_step", "method.difference_step", spec.difference_step, difference,
                                    "a number in [0, 0.3] (a step in ln p; 0: the prior sensitivities)");
      spec.seeds = integer(*t, "seeds", "method.seeds", spec.seeds, 1);
      spec.jobs = integer(*t, "jobs", "method.jobs", 0, 0);
      spec.threads_per_run = integer(*t, "threads_per_run", "method.threads_per_run", 0, 0);
    }
    if (const toml::table* t = table(root_, "output", "")) {
      check_names(*t, "output", {"prefix"});
      const std::string prefix = string(*t, "prefix", "output.prefix", false);
      if (!prefix.empty()) spec.output = prefix;
    }
  }

  std::string source_;
  toml::table root_;
};

}  // namespace

CalibrationSpec parse_calibration(const std::string& text, const std::string& source_name) {
  return TargetsReader(text, source_name).read();
}

CalibrationSpec load_calibration(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot read the targets file");
  std::ostringstream text;
  text << in.rdbuf();
  return parse_calibration(text.str(), path);
}

// ---- The solver ----------------------------------------------------------------------------

namespace {

// Depth-first search over the assignments of distinct targets to parameters (or none).
struct Assignment {
  const std::vector<double>& prior;
  int targets, parameters;
  std::vector<int> current, best;
  std::vector<bool> used;
  int best_count = -1;
  double best_score = -INFINITY;

  void search(int j, int count, double score) {
    if (j == parameters) {
      if (count > best_count || (count == best_count && score > best_score)) {
        best_count = count;
        best_score = score;
        best = current;
      }
      return;
    }
    current[j] = -1;
    search(j + 1, count, score);
    for (int i = 0; i < targets; ++i) {
      const double s = std::fabs(prior[i * parameters + j]);
      if (used[i] || s == 0.0) continue;
      used[i] = true;
      current[j] = i;
      search(j + 1, count + 1, score + std::log(s));
      used[i] = false;
    }
    current[j] = -1;
  }
};

}  // namespace

std::vector<int> main_targets(const std::vector<double>& prior, int targets, int parameters) {
  // The pairing with the most pairs, and among those the largest product of sensitivities
  // (e.g. phi_B goes to E0, not to the UCS it also moves, when sigma_t can take the UCS).
  Assignment a{prior, targets, parameters, std::vector<int>(parameters, -1), std::vector<int>(parameters, -1),
               std::vector<bool>(targets, false)};
  a.search(0, 0, 0.0);
  return a.best;
}

namespace {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

// Worst error in units of its tolerance (<= 1: every target met).
double worst_error(const CalibrationIteration& it, const std::vector<double>& tolerance) {
  if (it.measured.empty()) return INFINITY;
  double worst = 0;
  for (std::size_t i = 0; i < it.errors.size(); ++i) worst = std::max(worst, std::fabs(it.errors[i]) / tolerance[i]);
  return worst;
}

// The sensitivities a noisy secant may estimate stay within a factor kTrust of the prior and
// keep its sign: the scaling laws are known to that accuracy, a measurement step is not.
constexpr double kTrust = 5.0;
// Steps smaller than this (in ln p) carry more noise than slope: the secant is not updated.
constexpr double kSmallestUpdateStep = 1e-3;
// A step whose misfit exceeds the best one's by this factor is a step too far.
constexpr double kWorse = 1.5;

void keep_trusted(Matrix& J, const Matrix& prior, const std::vector<int>& target_of) {
  for (int j = 0; j < J.cols(); ++j) {
    const int i = target_of[j];
    if (i < 0 || prior(i, j) == 0.0) continue;
    const double p = prior(i, j);
    double v = J(i, j);
    if (v * p <= 0) v = p;
    const double lo = std::fabs(p) / kTrust, hi = std::fabs(p) * kTrust;
    J(i, j) = std::copysign(std::min(hi, std::max(lo, std::fabs(v))), p);
  }
}

// Fills errors and within_tolerance of an evaluation from its measurement (cleared when it failed).
void assess(CalibrationIteration& it, const std::vector<double>& targets, const std::vector<double>& tolerance) {
  const std::size_t m = targets.size();
  const bool ok = it.measured.size() == m &&
                  std::all_of(it.measured.begin(), it.measured.end(), [](double v) { return std::isfinite(v) && v > 0; });
  it.errors.clear();
  if (!ok) it.measured.clear();
  for (std::size_t i = 0; ok && i < m; ++i) it.errors.push_back(it.measured[i] / targets[i] - 1.0);
  it.within_tolerance = ok && worst_error(it, tolerance) <= 1.0;
}

Vector log_residual(const std::vector<double>& measured, const std::vector<double>& targets) {
  Vector r(targets.size());
  for (std::size_t i = 0; i < targets.size(); ++i) r(i) = std::log(measured[i] / targets[i]);
  return r;
}

// Evaluates `model` at `point`, assesses it and appends it to `history` (shown to on_iteration).
CalibrationIteration evaluate_into(const CalibrationModel& model, const std::vector<double>& point,
                                   const std::vector<double>& targets, const std::vector<double>& tolerance,
                                   std::vector<CalibrationIteration>& history,
                                   const std::function<void(const CalibrationIteration&)>& on_iteration) {
  CalibrationIteration it;
  it.index = static_cast<int>(history.size()) + 1;
  it.parameters = point;
  it.measured = model(point, it);
  assess(it, targets, tolerance);
  history.push_back(it);
  if (on_iteration) on_iteration(it);
  return it;
}

}  // namespace

SecantState solve_secant(const CalibrationModel& model, const std::vector<double>& start,
                         const std::vector<double>& targets, const SecantOptions& options,
                         const std::function<void(const CalibrationIteration&)>& on_iteration,
                         const std::function<std::string()>& check_budget, SecantState state) {
  const int n = static_cast<int>(start.size()), m = static_cast<int>(targets.size());
  if (static_cast<int>(options.prior.size()) != m * n || static_cast<int>(options.lower.size()) != n ||
      static_cast<int>(options.upper.size()) != n || static_cast<int>(options.tolerance.size()) != m ||
      (!options.start_measured.empty() && static_cast<int>(options.start_measured.size()) != m))
    throw std::logic_error("solve_secant: sizes of prior, bounds, tolerances or start measurement do not match");
  const Matrix prior = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(options.prior.data(), m, n);
  const bool carried = static_cast<int>(state.sensitivity.size()) == m * n;
  Matrix J = prior;
  if (carried)
    J = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(state.sensitivity.data(), m, n);
  const std::vector<int> target_of = main_targets(options.prior, m, n);
  Vector lo(n), hi(n), weight(m);
  for (int j = 0; j < n; ++j) {
    lo(j) = std::log(options.lower[j]);
    hi(j) = std::log(options.upper[j]);
  }
  for (int i = 0; i < m; ++i) weight(i) = 1.0 / options.tolerance[i];
  const double max_step = std::log(options.max_step_factor);
  double trust = max_step;  // the largest change of any ln p in one step (a trust region)
  auto misfit = [&](const Vector& residual) { return (weight.asDiagonal() * residual).norm(); };

  int evaluations = 0;
  double best = INFINITY;
  bool met = false;  // some evaluation has every target within tolerance
  auto consider = [&](const CalibrationIteration& it) {
    const double worst = worst_error(it, options.tolerance);
    if (worst < best) {
      best = worst;
      state.parameters = it.parameters;
    }
    if (it.within_tolerance && !met) {
      met = true;
      state.parameters = it.parameters;
    }
  };
  auto evaluate = [&](const Vector& x, Vector& r) {
    std::vector<double> point(n);
    for (int j = 0; j < n; ++j) point[j] = std::exp(x(j));
    const CalibrationIteration it = evaluate_into(model, point, targets, options.tolerance, state.history, on_iteration);
    ++evaluations;
    if (!it.measured.empty()) r = log_residual(it.measured, targets);
    consider(it);
    return !it.measured.empty();
  };
  auto stop_for_budget = [&] {
    if (evaluations >= options.max_evaluations) {
      state.stop_reason = "most evaluations of this stage reached";
      return true;
    }
    const std::string reason = check_budget ? check_budget() : "";
    if (!reason.empty()) state.stop_reason = reason;
    return !reason.empty();
  };

  Vector x(n), r(m);
  for (int j = 0; j < n; ++j) x(j) = std::min(hi(j), std::max(lo(j), std::log(start[j])));
  state.converged = false;
  if (!options.start_measured.empty()) {
    CalibrationIteration given;
    given.parameters = start;
    given.measured = options.start_measured;
    assess(given, targets, options.tolerance);
    r = log_residual(given.measured, targets);
    consider(given);
  } else if (!evaluate(x, r)) {
    state.stop_reason = "the first evaluation failed";
    return state;
  }
  Vector x_best = x, r_best = r;

  // Measured first sensitivities: one forward difference per parameter (backward at the upper
  // bound). The Newton steps then start from the best of these points.
  bool stopped = false;
  if (options.difference_step > 0 && !carried) {
    for (int j = 0; j < n && !met; ++j) {
      if ((stopped = stop_for_budget())) break;
      Vector xj = x;
      xj(j) = x(j) + options.difference_step <= hi(j) ? x(j) + options.difference_step : x(j) - options.difference_step;
      Vector rj;
      if (!evaluate(xj, rj)) continue;  // the prior column stays
      J.col(j) = (rj - r) / (xj(j) - x(j));
      if (misfit(rj) < misfit(r_best)) {
        x_best = xj;
        r_best = rj;
      }
    }
    x = x_best;
    r = r_best;
  }
  // A noisy secant may move J only within a factor kTrust of where this stage began.
  const Matrix anchor = options.difference_step > 0 || carried ? J : prior;

  for (; !stopped;) {
    if (met) {
      state.converged = true;
      state.stop_reason = "every target within its tolerance";
      break;
    }
    if (stop_for_budget()) break;
    // The step: Newton on the coupled system (least squares, weighted by 1/tolerance), or one
    // secant step per parameter on its main target with the others held.
    Vector step = Vector::Zero(n);
    if (options.broyden) {
      const Matrix WJ = weight.asDiagonal() * J;
      step = -WJ.completeOrthogonalDecomposition().solve(weight.asDiagonal() * r);
    } else {
      for (int j = 0; j < n; ++j)
        if (target_of[j] >= 0) step(j) = -r(target_of[j]) / J(target_of[j], j);
    }
    const double largest = step.cwiseAbs().maxCoeff();
    if (largest > trust) step *= trust / largest;  // keeps the direction
    Vector x_new = (x + step).cwiseMax(lo).cwiseMin(hi);
    if ((x_new - x).cwiseAbs().maxCoeff() < 1e-9) {
      state.stop_reason = "the targets are out of reach within the bounds (every step would leave them)";
      break;
    }
    Vector r_new;
    bool ok = evaluate(x_new, r_new);
    for (int halving = 0; !ok && halving < 2 && evaluations < options.max_evaluations; ++halving) {
      x_new = x + 0.5 * (x_new - x);  // a failed run (instability): retry nearer the last good point
      ok = evaluate(x_new, r_new);
    }
    if (!ok) {
      state.stop_reason = "runs failed near the last good point";
      break;
    }
    const Vector dx = x_new - x, dr = r_new - r;
    if (options.broyden) {
      if (dx.norm() > kSmallestUpdateStep) J += (dr - J * dx) * dx.transpose() / dx.squaredNorm();
    } else {
      for (int j = 0; j < n; ++j) {
        const int i = target_of[j];
        if (i >= 0 && std::fabs(dx(j)) > kSmallestUpdateStep) J(i, j) = dr(i) / dx(j);
      }
    }
    keep_trusted(J, anchor, target_of);
    // Trust region: a step that made the misfit clearly worse than the best point's sends the
    // next step from the best point with half the reach (the secant it gave is kept); a better
    // point widens the reach again.
    if (misfit(r_new) < misfit(r_best)) {
      x_best = x_new;
      r_best = r_new;
      trust = std::min(max_step, 1.5 * trust);
    } else if (misfit(r_new) > kWorse * misfit(r_best)) {
      trust *= 0.5;
      x_new = x_best;
      r_new = r_best;
    }
    if (trust < kSmallestUpdateStep) {
      state.stop_reason = "steps shrank below the noise of the measurements";
      break;
    }
    x = x_new;
    r = r_new;
  }
  state.sensitivity.assign(static_cast<std::size_t>(m) * n, 0.0);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) state.sensitivity[i * n + j] = J(i, j);
  return state;
}

SecantState solve_mapped(const CalibrationModel& cheap, const CalibrationModel& full, const std::vector<double>& start,
                         const std::vector<double>& targets, const SecantOptions& options, int cheap_evaluations,
                         int full_evaluations, const std::function<void(const CalibrationIteration&)>& on_iteration,
                         const std::function<std::string()>& check_budget,
                         const std::function<void(const std::vector<double>& ratio)>& on_mapping) {
  const std::size_t m = targets.size();
  SecantState result;
  double best_full = INFINITY;
  // One evaluation of the full model, kept in the history; true when it met every target.
  auto evaluate_full = [&](const std::vector<double>& point, std::vector<double>& measured) {
    const CalibrationIteration it = evaluate_into(full, point, targets, options.tolerance, result.history, on_iteration);
    measured = it.measured;
    const double worst = worst_error(it, options.tolerance);
    if (worst < best_full) {
      best_full = worst;
      result.parameters = point;
    }
    return it.within_tolerance;
  };

  std::vector<double> point = start, full_measured, cheap_measured;
  int full_done = 0, cheap_done = 0;
  SecantState cheap_state;  // carries J from one cheap stage to the next
  for (;;) {
    ++full_done;
    if (evaluate_full(point, full_measured)) {
      result.converged = true;
      result.stop_reason = "every target within its tolerance";
      break;
    }
    if (full_measured.empty()) {
      result.stop_reason = "the run on the full model failed";
      break;
    }
    if (full_done >= full_evaluations) {
      result.stop_reason = "most evaluations of the full model reached";
      break;
    }
    if (cheap_measured.empty()) {  // the cheap model at the same point
      const CalibrationIteration it = evaluate_into(cheap, point, targets, options.tolerance, result.history, on_iteration);
      ++cheap_done;
      if (it.measured.empty()) {
        result.stop_reason = "the run on the cheap model failed";
        break;
      }
      cheap_measured = it.measured;
    }
    std::vector<double> ratio(m), mapped(m);
    for (std::size_t i = 0; i < m; ++i) {
      ratio[i] = full_measured[i] / cheap_measured[i];
      mapped[i] = targets[i] / ratio[i];
    }
    if (on_mapping) on_mapping(ratio);
    const std::string reason = check_budget ? check_budget() : "";
    if (!reason.empty() || cheap_done >= cheap_evaluations) {
      result.stop_reason = reason.empty() ? "most evaluations of the cheap model reached" : reason;
      break;
    }
    // The cheap stage aims at half the tolerance: the ratio holds only near where it was measured.
    SecantOptions stage = options;
    for (double& t : stage.tolerance) t *= 0.5;
    stage.start_measured = cheap_measured;
    stage.max_evaluations = cheap_evaluations - cheap_done;
    const std::size_t before = result.history.size();
    const std::vector<double> stage_start = point;
    cheap_state.history = result.history;
    cheap_state = solve_secant(cheap, point, mapped, stage, on_iteration, check_budget, cheap_state);
    cheap_done += static_cast<int>(cheap_state.history.size() - before);
    result.history = cheap_state.history;
    result.sensitivity = cheap_state.sensitivity;
    point = cheap_state.parameters;
    if (point == stage_start) {
      result.stop_reason = "the cheap stage found no better point than the last full evaluation";
      break;
    }
    cheap_measured.clear();  // the cheap measurement at the new point, for the next ratio
    for (std::size_t k = before; k < result.history.size(); ++k)
      if (result.history[k].parameters == point && !result.history[k].measured.empty()) cheap_measured = result.history[k].measured;
  }
  return result;
}

// ---- Helpers of the DEM calibration ---------------------------------------------------------

double gap_from_compaction_strain(double compaction_strain, double length, double n, double bonded_fraction) {
  if (bonded_fraction >= 1.0) return 0.0;
  return compaction_strain * length / ((n - 1.0) * (1.0 - bonded_fraction));
}

double particles_along_axis(int dimension, const std::vector<double>& radius, double width, double depth,
                            double height, const std::string& shape) {
  // A line along the axis at a random lateral position meets particle i with probability
  // (its cross-section seen along the axis) / (the specimen's cross-section).
  double seen = 0;
  for (double r : radius) seen += dimension == 2 ? 2.0 * r : M_PI * r * r;
  double section = width;
  if (dimension == 3) section = shape == "cylinder" ? M_PI * 0.25 * width * width : width * depth;
  (void)height;
  return seen / section;
}

void start_from_fragment(CalibrationSpec& spec, const std::string& fragment) {
  for (const std::string& o : fragment_overrides(fragment)) {
    const auto eq = o.find('=');
    for (auto& p : spec.free) {
      if (o.substr(0, eq) != p.key) continue;
      const double v = std::strtod(o.c_str() + eq + 1, nullptr);
      if (!(v >= p.lower && v <= p.upper))
        throw InputError(fragment + ": " + p.key + " = " + o.substr(eq + 1) + " is outside the bounds [" +
                         std::to_string(p.lower) + ", " + std::to_string(p.upper) + "] of " + spec.source_name);
      p.start = v;
    }
  }
}

std::vector<std::string> fragment_overrides(const std::string& path) {
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw InputError(path + ":" + std::to_string(e.source().begin.line) + ": " + std::string(e.description()));
  }
  std::vector<std::string> out;
  auto add = [&](const std::string& key, const toml::node& value) {
    if (value.is_table()) throw InputError(path + ": " + key + ": a fragment holds tables of keys, one level deep");
    std::ostringstream os;
    value.visit([&os](const auto& v) { os << v; });
    out.push_back(key + "=" + os.str());
  };
  for (auto&& [k, node] : root) {
    const std::string name(k.str());
    if (auto* t = node.as_table()) {
      for (auto&& [mk, member] : *t) add(name + "." + std::string(mk.str()), member);
    } else {
      add(name, node);
    }
  }
  return out;
}

// ---- The DEM calibration -------------------------------------------------------------------

namespace {

// Prior sensitivities d ln(target) / d ln(parameter): the scaling laws of spec calibration.md
// (E linear in E*, strength homogeneous in sigma_t and c at a fixed ratio), sized on the 2D
// red-bed runs of docs/calibration.md, "Exploration": the manual sweep of docs/calibration-2d.md
// (phi_B 0.5 -> 0.95) and four small-specimen runs at phi_B 0.4 -> 0.55 with g0 tied. Per unit
// ln phi_B: E +0.7 to +2.2, E0 +1.9 to +3.4, E0/E +1.2, UCS +2.3 to +3.4; UCS +0.77 per unit
// ln sigma_t at phi_B 0.4 (friction of the gapped joints carries part of the load). Off the
// main pairs they only shape the first steps; Broyden's update corrects them.
double prior_sensitivity(const CalibrationTarget& target, const std::string& key, bool cohesion_tied) {
  const std::string& q = target.quantity;
  const bool stiffness = q == "modulus" || q == "initial_modulus";
  const bool strength = q == "ucs" || q == "peak" || q == "brazilian";
  if (key == "material.effective_modulus") return stiffness ? 1.0 : 0.0;
  if (key == "flat_joint.bonded_fraction") {
    if (q == "modulus") return 1.5;
    if (q == "initial_modulus") return 2.7;
    if (q == "modulus_ratio") return 1.2;
    if (q == "ucs") return 2.8;
    if (q == "peak" || q == "brazilian") return 2.0;
    return 0.0;
  }
  if (key == "flat_joint.tensile_strength") {
    if (!strength) return 0.0;
    if (cohesion_tied) return q == "brazilian" ? 1.0 : q == "ucs" ? 0.8 : 0.6;  // friction adds, more so under confinement
    return q == "brazilian" ? 0.9 : q == "ucs" ? 0.6 : 0.3;
  }
  if (key == "flat_joint.cohesion") {
    if (!strength) return 0.0;
    return q == "brazilian" ? 0.1 : q == "ucs" ? 0.4 : 0.5;
  }
  if (key == "flat_joint.gap") {
    // Wider gaps close later: a softer compaction stage, little change of E.
    if (q == "initial_modulus") return -0.3;
    if (q == "modulus_ratio") return -0.2;
    if (q == "modulus") return -0.1;
    return 0.0;
  }
  if (key == "material.stiffness_ratio") {
    if (q == "poisson_ratio") return 0.5;  // softer shear, more lateral strain
    if (stiffness) return -0.2;
    return 0.0;
  }
  return 0.0;
}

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

// The shortest text that reads back to the same double (the runs and the fragment agree).
std::string real_text(double v) {
  char buf[40];
  for (int digits = 6; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  if (s.find_first_of(".en") == std::string::npos) s += ".0";  // a TOML float
  return s;
}

// Parameters are rounded to 6 significant digits, so that the table, the log and the fragment
// hold what was run.
double rounded(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return std::strtod(buf, nullptr);
}

// One laboratory test that the targets need.
struct LabTest {
  std::string name;                    // ucs | brazilian | triaxial_<sigma3 MPa>
  std::vector<std::string> overrides;  // its loading keys
};

std::vector<LabTest> tests_for(const std::vector<CalibrationTarget>& targets) {
  std::vector<LabTest> tests;
  auto add = [&](const LabTest& t) {
    for (const auto& have : tests)
      if (have.name == t.name) return;
    tests.push_back(t);
  };
  for (const auto& t : targets) {
    if (t.quantity == "brazilian") {
      add({"brazilian", {"loading.mode=\"brazilian\""}});
    } else if (t.quantity == "peak") {
      char name[64];
      std::snprintf(name, sizeof name, "triaxial_%gMPa", t.confining_stress / 1e6);
      add({name, {"loading.mode=\"triaxial\"", "loading.confining_stress=" + real_text(t.confining_stress)}});
    } else {
      add({"ucs", {"loading.mode=\"uniaxial\""}});
    }
  }
  return tests;
}

std::string test_of(const CalibrationTarget& t) {
  if (t.quantity == "brazilian") return "brazilian";
  if (t.quantity != "peak") return "ucs";
  char name[64];
  std::snprintf(name, sizeof name, "triaxial_%gMPa", t.confining_stress / 1e6);
  return name;
}

// The measured value of a target from its test's /curve_analysis row (docs/output.md), read
// from the child's HDF5 file at full precision; NaN when the run did not give it.
double measured_value(const CalibrationTarget& t, const std::string& run_file) {
  std::map<std::string, std::vector<double>> row;
  try {
    row = read_table(run_file, "curve_analysis");
  } catch (const InputError&) {
    return NAN;
  }
  auto column = [&](const char* name) {
    const auto it = row.find(name);
    return it == row.end() || it->second.empty() ? NAN : it->second.back();
  };
  if (t.quantity == "ucs") return column("peak_deviator");
  if (t.quantity == "modulus") return column("modulus");
  if (t.quantity == "initial_modulus") return column("initial_modulus");
  if (t.quantity == "modulus_ratio") return column("initial_modulus") / column("modulus");
  if (t.quantity == "poisson_ratio") return column("poisson_ratio");
  // brazilian: the peak of 2F / (pi D t), which the Brazilian test records as its axial stress.
  return column("peak_axial_stress");
}

// ---- Child processes ----

struct Job {
  std::vector<std::string> args;  // after the executable
  std::string output;             // its HDF5 file (runs)
  std::string log;                // its stdout and stderr
  int threads = 1;
  int exit_code = -1;
};

pid_t spawn(const std::string& executable, const Job& job) {
  std::vector<std::string> words = {executable};
  words.insert(words.end(), job.args.begin(), job.args.end());
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  const std::string threads = std::to_string(job.threads);
  const pid_t pid = fork();
  if (pid < 0) throw RuntimeError("calibrate: cannot start a run (fork failed)");
  if (pid == 0) {
    const int fd = open(job.log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
      close(fd);
    }
    setenv("OMP_NUM_THREADS", threads.c_str(), 1);
    execv(executable.c_str(), argv.data());
    _exit(127);
  }
  return pid;
}

// Runs the jobs, `parallel` at a time; `status` is called about once a second while they run.
void run_jobs(std::vector<Job>& jobs, const std::string& executable, int parallel,
              const std::function<void(int running, int done)>& status) {
  std::map<pid_t, std::size_t> running;
  std::size_t next = 0, done = 0;
  auto last_status = std::chrono::steady_clock::now();
  while (done < jobs.size()) {
    while (static_cast<int>(running.size()) < parallel && next < jobs.size()) {
      running[spawn(executable, jobs[next])] = next;
      ++next;
    }
    int wstatus = 0;
    const pid_t pid = waitpid(-1, &wstatus, WNOHANG);
    if (pid > 0 && running.count(pid)) {
      Job& job = jobs[running[pid]];
      job.exit_code = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : 128 + (WIFSIGNALED(wstatus) ? WTERMSIG(wstatus) : 0);
      running.erase(pid);
      ++done;
      continue;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    const auto now = std::chrono::steady_clock::now();
    if (status && now - last_status > std::chrono::seconds(1)) {
      status(static_cast<int>(running.size()), static_cast<int>(done));
      last_status = now;
    }
  }
}

std::string self_executable() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw RuntimeError("calibrate: cannot find the fjdem executable (/proc/self/exe)");
  return p.string();
}

// ---- The calibration run ----

class Calibration {
 public:
  Calibration(const CalibrationSpec& spec, const CalibrateOptions& options)
      : spec_(spec), options_(options), start_time_(std::chrono::steady_clock::now()) {
    executable_ = options.executable.empty() ? self_executable() : options.executable;
    const fs::path folder = fs::path(spec.source_name).parent_path();
    scene_path_ = (folder / spec.scene).lexically_normal().string();
    runs_dir_ = spec.output + "_runs";
    log_file_ = spec.output + "_log.csv";
    fragment_file_ = spec.output + "_fragment.toml";
    terminal_ = !options.quiet && isatty(2);
  }

  CalibrationResult run() {
    const Scene base = load_scene(scene_path_, spec_.scene_overrides);
    dimension_ = base.dimension;
    element_bonding_ = base.flat_joint.bonding == "element";
    check_parameters(base);
    if (options_.check_only) return print_plan(base);
    fs::create_directories(runs_dir_);
    prepare_specimens(base);
    tests_ = tests_for(spec_.targets);
    const int cores = std::max(1u, std::thread::hardware_concurrency());
    jobs_ = spec_.jobs > 0 ? spec_.jobs : std::min<int>(cores, static_cast<int>(tests_.size()) * spec_.seeds);
    base_seed_ = static_cast<long>(base.seed);
    threads_ = spec_.threads_per_run > 0 ? spec_.threads_per_run : std::max(1, cores / jobs_);
    print_header();
    open_log();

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
    const auto show = [this](const CalibrationIteration& it) { record(it); };
    const auto show_mapping = [this](const std::vector<double>& ratio) { print_mapping(ratio); };

    // With a small specimen: space mapping (the full specimen at the start, the small one driven
    // to the targets scaled by full / small, then verified on the full one). Without: every step
    // on the full specimen.
    SecantState state;
    if (!small_specimen_.empty() && spec_.small_iterations > 0) {
      reserve_verification_ = true;
      state = solve_mapped(model("small", small_specimen_), model("full", full_specimen_), start, targets, options,
                           spec_.small_iterations, spec_.full_iterations, show, budget, show_mapping);
    } else {
      options.max_evaluations = spec_.full_iterations;
      state = solve_secant(model("full", full_specimen_), start, targets, options, show, budget);
    }
    const bool verified = std::any_of(state.history.begin(), state.history.end(),
                                      [](const CalibrationIteration& it) { return it.stage == "full" && !it.measured.empty(); });

    CalibrationResult result;
    result.converged = verified && state.converged;
    result.stop_reason = state.stop_reason;
    result.iterations = state.history;
    result.runs = runs_;
    result.minutes = minutes();
    result.log_file = log_file_;
    result.fragment_file = fragment_file_;
    const std::vector<double> final_point = state.parameters.empty() ? start : state.parameters;
    for (const auto& [key, value] : scene_values(final_point)) {
      result.keys.push_back(key);
      result.values.push_back(value);
    }
    write_fragment(result, verified ? best_full(state) : nullptr);
    std::printf("%s: %s; %d runs, %.1f minutes\n", result.converged ? "calibrated" : "not calibrated",
                result.stop_reason.c_str(), result.runs, result.minutes);
    std::printf("fragment: %s (fjdem run %s --set-file %s)\nlog: %s\n", fragment_file_.c_str(), scene_path_.c_str(),
                fragment_file_.c_str(), log_file_.c_str());
    return result;
  }

 private:
  // `fjdem calibrate --check`: what would run, the scaling-law sensitivities and the pairing.
  CalibrationResult print_plan(const Scene& base) {
    tests_ = tests_for(spec_.targets);
    std::printf("targets file %s is valid; base scene %s (%dD)\n", spec_.source_name.c_str(), scene_path_.c_str(),
                base.dimension);
    std::printf("  tests per iteration:");
    for (const auto& t : tests_) std::printf(" %s", t.name.c_str());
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
    for (const auto& p : spec_.free)
      std::printf("  free %s in [%g, %g], start %g\n", p.key.c_str(), p.lower, p.upper,
                  std::isnan(p.start) ? base_value(p.key) : p.start);
    CalibrationResult result;
    result.stop_reason = "check only";
    return result;
  }

  double minutes() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time_).count() / 60.0;
  }

  std::string budget_left() const {
    // The budget checks of space mapping are all before small runs: each keeps one iteration's
    // runs for the verification on the full specimen that follows the small stage.
    const int per_evaluation = static_cast<int>(tests_.size()) * spec_.seeds;
    const int reserve = reserve_verification_ ? per_evaluation : 0;
    if (runs_ + reserve + per_evaluation > spec_.max_runs) return "budget.runs spent";
    if (minutes() >= spec_.max_minutes) return "budget.minutes spent";
    return "";
  }

  double base_value(const std::string& key) const {
    const Scene base = load_scene(scene_path_, spec_.scene_overrides);
    for (const auto& [k, v] : resolved_parameters(base))
      if (k == key) return std::strtod(v.c_str(), nullptr);
    throw std::logic_error("calibrate: no scene key " + key);
  }

  // The bounds must be values the scene accepts; a bad one fails here, before any run.
  void check_parameters(const Scene& base) const {
    if (!base.flat_joint.enabled)
      for (const auto& p : spec_.free)
        if (p.key.rfind("flat_joint.", 0) == 0)
          throw InputError(spec_.source_name + ": free " + p.key + ": the base scene " + scene_path_ +
                           " has flat_joint.enabled = false");
    for (const auto& p : spec_.free)
      for (double v : {p.lower, p.upper}) {
        std::vector<std::string> overrides = spec_.scene_overrides;
        overrides.push_back(p.key + "=" + real_text(v));
        try {
          load_scene(scene_path_, overrides);
        } catch (const InputError& e) {
          throw InputError(spec_.source_name + ": free " + p.key + " bound " + real_text(v) +
                           " is not a value the scene accepts: " + e.what());
        }
      }
  }

  // Packs what is missing (once, both at the same time) and counts particles along the axis.
  void prepare_specimens(const Scene& base) {
    const fs::path folder = fs::path(spec_.source_name).parent_path();
    auto given = [&](const std::string& path) { return (folder / path).lexically_normal().string(); };
    std::vector<Job> packs;
    if (!spec_.full_specimen.empty()) {
      full_specimen_ = given(spec_.full_specimen);
    } else if (!base.specimen.load_from.empty()) {
      full_specimen_ = base.specimen.load_from;
    } else {
      full_specimen_ = runs_dir_ + "/full_specimen.h5";
      packs.push_back(pack_job(full_specimen_, {}));
    }
    if (!spec_.small_specimen.empty()) {
      small_specimen_ = given(spec_.small_specimen);
    } else if (spec_.small_width > 0) {
      small_specimen_ = runs_dir_ + "/small_specimen.h5";
      packs.push_back(pack_job(small_specimen_, {"specimen.width=" + real_text(spec_.small_width),
                                                 "specimen.height=" + real_text(spec_.small_height)}));
    }
    for (const std::string& f : {full_specimen_, small_specimen_})
      if (!f.empty() && !fs::exists(f) && std::none_of(packs.begin(), packs.end(), [&](const Job& j) { return j.args[3] == f; }))
        throw InputError(spec_.source_name + ": specimen file " + f + " does not exist (make one with fjdem pack)");
    if (!packs.empty()) {
      std::printf("packing %zu specimen(s) once: %s\n", packs.size(), packs.size() == 2 ? "full and small" : packs[0].args[3].c_str());
      std::fflush(stdout);
      for (auto& j : packs) j.threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / static_cast<int>(packs.size()));
      run_jobs(packs, executable_, static_cast<int>(packs.size()), [this](int running, int) { status("packing", running); });
      clear_status();
      for (const auto& j : packs)
        if (j.exit_code != 0) throw RuntimeError("calibrate: packing failed, see " + j.log);
    }
    const SpecimenData full = read_specimen(full_specimen_);
    full_particles_ = full.count();
    if (!small_specimen_.empty()) small_particles_ = read_specimen(small_specimen_).count();
    axis_length_ = full.height;
    particles_along_axis_ = spec_.particles_along_axis > 0
                                ? spec_.particles_along_axis
                                : particles_along_axis(full.dimension, full.radius, full.width, full.depth, full.height, full.shape);
  }

  Job pack_job(const std::string& file, const std::vector<std::string>& extra) const {
    Job j;
    j.args = {"pack", scene_path_, "--output", file, "--quiet"};
    for (const auto& o : spec_.scene_overrides) j.args.insert(j.args.end(), {"--set", o});
    for (const auto& o : extra) j.args.insert(j.args.end(), {"--set", o});
    j.log = file + ".log";
    return j;
  }

  // Every scene key a point sets: the free parameters and what is tied to them.
  std::vector<std::pair<std::string, double>> scene_values(const std::vector<double>& point) const {
    std::vector<std::pair<std::string, double>> values;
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
      values.emplace_back("flat_joint.gap", rounded(gap_from_compaction_strain(spec_.compaction_strain, axis_length_,
                                                                                particles_along_axis_,
                                                                                element_bonding_ ? 0.0 : bonded)));
    }
    return values;
  }

  CalibrationModel model(const std::string& stage, const std::string& specimen) {
    return [this, stage, specimen](const std::vector<double>& point, CalibrationIteration& it) {
      const auto t0 = std::chrono::steady_clock::now();
      it.stage = stage;
      std::vector<Job> jobs;  // test k, seed s at k * seeds + s
      const int seeds = spec_.seeds;
      for (const auto& test : tests_) {
        for (int s = 0; s < seeds; ++s) {
          Job j;
          char stem[256];
          std::snprintf(stem, sizeof stem, "%s/it%02d_%s_%s", runs_dir_.c_str(), it.index, stage.c_str(), test.name.c_str());
          std::string name = stem;
          if (seeds > 1) name += "_seed" + std::to_string(base_seed_ + s);
          j.output = name + ".h5";
          j.args = {"run", scene_path_, "--output", j.output, "--quiet"};
          std::vector<std::string> overrides = spec_.scene_overrides;
          for (const auto& [key, value] : scene_values(point)) overrides.push_back(key + "=" + real_text(value));
          overrides.push_back("specimen.load_from=\"" + specimen + "\"");
          if (seeds > 1) overrides.push_back("seed=" + std::to_string(base_seed_ + s));  // a new draw of the bonds
          overrides.insert(overrides.end(), test.overrides.begin(), test.overrides.end());
          for (const auto& o : overrides) j.args.insert(j.args.end(), {"--set", o});
          j.log = name + ".log";
          j.threads = threads_;
          jobs.push_back(j);
        }
      }
      run_jobs(jobs, executable_, jobs_, [&](int running, int) {
        status("iteration " + std::to_string(it.index) + " (" + stage + ")", running);
      });
      clear_status();
      runs_ += static_cast<int>(jobs.size());
      it.runs = static_cast<int>(jobs.size());
      it.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      // Each target: the mean over the seeds, and their relative standard deviation.
      std::vector<double> measured;
      it.spread.clear();
      for (const auto& target : spec_.targets) {
        const std::string test = test_of(target);
        for (std::size_t k = 0; k < tests_.size(); ++k) {
          if (tests_[k].name != test) continue;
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

  // The small-to-full factors of the space mapping, and the targets the small stage now aims at.
  void print_mapping(const std::vector<double>& ratio) const {
    std::printf("  full / small:");
    for (std::size_t i = 0; i < ratio.size(); ++i) std::printf(" %s %.3f", spec_.targets[i].label().c_str(), ratio[i]);
    std::printf("; small targets:");
    for (std::size_t i = 0; i < ratio.size(); ++i)
      std::printf(" %.4g", spec_.targets[i].value / ratio[i] * target_column(spec_.targets[i]).scale);
    std::printf(" (within half the tolerance)\n");
    std::fflush(stdout);
  }

  void status(const std::string& what, int running) const {
    if (!terminal_) return;
    std::fprintf(stderr, "\r  %s: %d run(s) going, %.1f min so far   ", what.c_str(), running, minutes());
    std::fflush(stderr);
  }

  void clear_status() const {
    if (!terminal_) return;
    std::fprintf(stderr, "\r%80s\r", "");
    std::fflush(stderr);
  }

  void print_header() {
    std::printf("calibrating %s: %zu target(s), %zu free parameter(s), update %s\n", scene_path_.c_str(),
                spec_.targets.size(), spec_.free.size(), spec_.update.c_str());
    std::printf("  full specimen %s (%zu particles)", full_specimen_.c_str(), full_particles_);
    if (!small_specimen_.empty()) std::printf(", small specimen %s (%zu particles)", small_specimen_.c_str(), small_particles_);
    std::printf("\n  tests per iteration: ");
    for (const auto& t : tests_) std::printf("%s ", t.name.c_str());
    if (spec_.seeds > 1) std::printf("x %d draws of the bonds (seed %ld..%ld), averaged ", spec_.seeds, base_seed_, base_seed_ + spec_.seeds - 1);
    std::printf("(%d at a time, %d thread(s) each)\n", jobs_, threads_);
    if (spec_.gap_formula)
      std::printf("  g0 = eps0 L / ((n - 1)%s), eps0 %g, L %g m, n %.1f\n", element_bonding_ ? "" : "(1 - phi_B)",
                  spec_.compaction_strain, axis_length_,
                  particles_along_axis_);
    if (spec_.cohesion_ratio > 0) std::printf("  c = %g sigma_t\n", spec_.cohesion_ratio);
    if (spec_.difference_step > 0)
      std::printf("  first sensitivities measured by differences of %g in ln p\n", spec_.difference_step);
    if (!small_specimen_.empty() && spec_.small_iterations > 0)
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

  void open_log() {
    std::ofstream log(log_file_);
    log << "iteration,stage";
    for (const auto& [key, value] : scene_values(std::vector<double>(spec_.free.size(), 0.5))) log << "," << key;
    for (const auto& t : spec_.targets) log << "," << t.label();
    for (const auto& t : spec_.targets) log << "," << t.label() << "_error";
    if (spec_.seeds > 1)
      for (const auto& t : spec_.targets) log << "," << t.label() << "_seed_spread";
    log << ",within_tolerance,seconds,runs\n";
  }

  void record(const CalibrationIteration& it) {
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

    std::ofstream log(log_file_, std::ios::app);
    log << it.index << "," << it.stage;
    for (const auto& [key, value] : scene_values(it.parameters)) log << "," << real_text(value);
    for (std::size_t i = 0; i < spec_.targets.size(); ++i) log << "," << (it.measured.empty() ? "nan" : real_text(it.measured[i]));
    for (std::size_t i = 0; i < spec_.targets.size(); ++i) log << "," << (it.measured.empty() ? "nan" : real_text(it.errors[i]));
    for (std::size_t i = 0; spec_.seeds > 1 && i < spec_.targets.size(); ++i)
      log << "," << (i < it.spread.size() ? real_text(it.spread[i]) : "nan");
    log << "," << (it.within_tolerance ? "true" : "false") << "," << real_text(std::round(it.seconds * 10) / 10) << ","
        << it.runs << "\n";
  }

  static const CalibrationIteration* best_full(const SecantState& state) {
    for (const auto& it : state.history)
      if (it.stage == "full" && it.parameters == state.parameters && !it.measured.empty()) return &it;
    return nullptr;
  }

  void write_fragment(const CalibrationResult& result, const CalibrationIteration* verified) const {
    std::ofstream out(fragment_file_);
    out << "# Calibrated by `fjdem calibrate " << spec_.source_name << "` on " << scene_path_ << ": "
        << (result.converged ? "every target within its tolerance" : "NOT converged (" + result.stop_reason + ")") << ", "
        << result.runs << " runs, " << real_text(std::round(result.minutes * 10) / 10) << " minutes.\n";
    if (verified) {
      out << "# Full specimen (" << full_particles_ << " particles), iteration " << verified->index << ":";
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
    out << "# Use: fjdem run " << scene_path_ << " --set-file " << fragment_file_ << "\n";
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

  const CalibrationSpec& spec_;
  CalibrateOptions options_;
  std::chrono::steady_clock::time_point start_time_;
  std::string executable_, scene_path_, runs_dir_, log_file_, fragment_file_;
  std::string full_specimen_, small_specimen_;
  std::size_t full_particles_ = 0, small_particles_ = 0;
  double axis_length_ = 0, particles_along_axis_ = 0;
  int dimension_ = 2, jobs_ = 1, threads_ = 1, runs_ = 0;
  long base_seed_ = 1;
  bool terminal_ = false;
  bool reserve_verification_ = false;
  bool element_bonding_ = false;  // base scene: flat_joint.bonding = "element"
  std::vector<LabTest> tests_;
};

}  // namespace

CalibrationResult calibrate(const CalibrationSpec& spec, const CalibrateOptions& options) {
  return Calibration(spec, options).run();
}

}  // namespace fjdem
