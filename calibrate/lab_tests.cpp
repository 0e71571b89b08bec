#include "calibrate/lab_tests.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>

#include "core/errors.hpp"
#include "io/run_tables.hpp"
#include "io/text.hpp"

namespace fjdem {

// ---- The ties' formulas --------------------------------------------------------------------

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

namespace detail {

// ---- The laboratory tests ------------------------------------------------------------------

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

std::string real_text(double v) { return toml_real(v, kShortDigits); }

double rounded(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return std::strtod(buf, nullptr);
}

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

}  // namespace detail

}  // namespace fjdem
