// The targets file of `fjdem calibrate` (docs/calibration.md): its names, the reader that checks
// every value, and the fragment of a calibration read back as a start or as scene overrides.
#include "calibrate/calibration.hpp"

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <set>
#include <sstream>

#include <toml++/toml.h>

#include "core/errors.hpp"
#include "io/text.hpp"

namespace fjdem {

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

// ---- Targets file --------------------------------------------------------------------------

namespace {

class TargetsReader {
 public:
  TargetsReader(const std::string& text, const std::string& source_name)
      : source_(source_name), root_(parse_toml(text, source_name)) {}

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
    throw InputError(value_message(source_line(source_, node), key, node_text(node, ValueStyle::kShort), allowed));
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
        fail(path(prefix, name), node, unknown_key_message(prefix, joined(allowed)));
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
    const std::optional<double> v = finite_number(*node);
    if (!v || !ok(*v)) fail(full_key, *node, "must be " + what);
    return *v;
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
        fail(where + ".max", *t->get("max"),
             "must be greater than " + where + ".min = " + node_text(*t->get("min"), ValueStyle::kShort));
      if (t->get("start")) {
        p.start = number(*t, "start", where + ".start", 0, positive, "a number > 0");
        if (p.start < p.lower || p.start > p.upper)
          fail(where + ".start", *t->get("start"),
               "must lie within [min, max] = [" + node_text(*t->get("min"), ValueStyle::kShort) + ", " +
                   node_text(*t->get("max"), ValueStyle::kShort) + "]");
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
      check_names(*t, "output", {"prefix", "checkpoint_minutes"});
      const std::string prefix = string(*t, "prefix", "output.prefix", false);
      if (!prefix.empty()) spec.output = prefix;
      spec.checkpoint_minutes = number(*t, "checkpoint_minutes", "output.checkpoint_minutes", spec.checkpoint_minutes,
                                       non_negative, "a number >= 0 (wall-clock minutes between a run's checkpoints; 0: only when stopped)");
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
  return parse_calibration(read_text_file(path, "the targets file"), path);
}

// ---- Fragments -----------------------------------------------------------------------------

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
  const toml::table root = parse_toml(read_text_file(path, "the fragment"), path);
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

}  // namespace fjdem
