// Calibration: the secant/Broyden solver on models with a known answer, the targets file and
// its errors, the g0 formula, fragments, and the Brazilian test that makes tensile strength a
// target.
#include <catch2/catch.hpp>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "calibrate/calibration.hpp"
#include "core/errors.hpp"
#include "lab/laboratory.hpp"
#include "io/scene.hpp"
#include "tests/support.hpp"

using namespace fjdem;
namespace fs = std::filesystem;

namespace {

// A smooth stand-in for the DEM response of a bonded specimen, shaped like the sweep of
// docs/calibration-2d.md: E linear in E* and growing with phi_B, E0 / E growing with phi_B, the
// UCS linear in sigma_t plus a frictional part that sigma_t does not scale.
std::vector<double> synthetic_specimen(const std::vector<double>& p) {
  const double e_star = p[0], phi = p[1], sigma_t = p[2];
  const double modulus = 0.6 * e_star * std::pow(phi, 0.8);
  const double initial_modulus = modulus * std::pow(phi, 1.3);
  const double ucs = 0.8 * sigma_t * std::pow(phi, 2.1) + 0.3e6;
  return {modulus, initial_modulus, ucs};
}

const std::vector<double> kTrue = {3.2e9, 0.42, 28e6};   // the known answer
const std::vector<double> kStart = {1.6e9, 0.92, 6e6};   // the 2D defaults before calibration

SecantOptions synthetic_options() {
  SecantOptions o;
  o.lower = {0.5e9, 0.1, 1e6};
  o.upper = {20e9, 1.0, 200e6};
  o.tolerance = {1e-4, 1e-4, 1e-4};  // far tighter than 5 %, to test convergence to the answer
  // The scaling laws of the calibration (calibrate/calibration.cpp prior_sensitivity), not the model's
  // own exponents: the solver must correct them.
  o.prior = {1.0, 1.5, 0.0,   // E
             1.0, 2.7, 0.0,   // E0
             0.0, 2.8, 0.8};  // UCS
  o.max_evaluations = 40;
  return o;
}

CalibrationModel synthetic_model(int& evaluations) {
  return [&evaluations](const std::vector<double>& p, CalibrationIteration& it) {
    ++evaluations;
    it.stage = "synthetic";
    return synthetic_specimen(p);
  };
}

void check_known_answer(const SecantState& state) {
  REQUIRE(state.converged);
  // Targets met to 1e-4 (log residuals) pin the parameters to about 1e-4 / (smallest singular
  // value of the sensitivities, ~0.3 here): 1e-3 relative is a safe bound.
  for (std::size_t j = 0; j < kTrue.size(); ++j) CHECK(state.parameters[j] == Approx(kTrue[j]).epsilon(1e-3));
}

fs::path write_file(const std::string& name, const std::string& text) {
  const fs::path p = fjdem::testing::scratch(name);
  std::ofstream(p) << text;
  return p;
}

const char* kGoodTargets = R"(
scene = "../scenes/ucs_2d_redbed.toml"
set = ["output.sample_interval=100"]

[targets]
ucs = 8.9e6
modulus = 974e6
initial_modulus = { value = 342e6, tolerance = 0.08 }
peak = [{ confining_stress = 3e6, value = 18e6 }]

[[free]]
key = "material.effective_modulus"
min = 1e9
max = 1e10
start = 3e9

[[free]]
key = "flat_joint.bonded_fraction"
min = 0.2
max = 1.0

[[free]]
key = "flat_joint.tensile_strength"
min = 1e6
max = 1e8

[ties]
cohesion_ratio = 2.0
gap_formula = true
particles_along_axis = 143

[specimen]
small_width = 0.025
small_height = 0.05

[budget]
runs = 12
minutes = 90
)";

// The good file with one line replaced, for the error cases.
std::string with(const std::string& from, const std::string& to) {
  std::string text = kGoodTargets;
  const auto at = text.find(from);
  REQUIRE(at != std::string::npos);
  return text.replace(at, from.size(), to);
}

std::string error_of(const std::string& text) {
  try {
    parse_calibration(text, "targets.toml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("Broyden steps from scaling-law sensitivities converge to the known parameters of a smooth model",
          "[calibration]") {
  int evaluations = 0;
  const auto state = solve_secant(synthetic_model(evaluations), kStart, synthetic_specimen(kTrue), synthetic_options());
  check_known_answer(state);
  // Superlinear near the answer: far fewer evaluations than the budget of 40.
  CHECK(evaluations <= 20);
  CHECK(state.history.size() == static_cast<std::size_t>(evaluations));
}

TEST_CASE("secant steps, each parameter on its main target with the others held, converge on the same model",
          "[calibration]") {
  SecantOptions options = synthetic_options();
  options.broyden = false;
  int evaluations = 0;
  const auto state = solve_secant(synthetic_model(evaluations), kStart, synthetic_specimen(kTrue), options);
  check_known_answer(state);
}

// The same specimen near the percolation of its bonds, where the DEM lives at phi_B ~ 0.35: E,
// E0 and the UCS move with phi_B some 10 times more steeply than the scaling-law prior says.
std::vector<double> steep_specimen(const std::vector<double>& p) {
  const double e_star = p[0], phi = p[1], sigma_t = p[2];
  const double modulus = 0.6 * e_star * std::pow(phi / 0.35, 10.0);
  const double initial_modulus = 0.35 * modulus * std::pow(phi / 0.35, 8.0);
  const double ucs = 0.06 * sigma_t * std::pow(phi / 0.35, 17.0);
  return {modulus, initial_modulus, ucs};
}

TEST_CASE("sensitivities measured by differences at the start reach a model ten times steeper than the prior",
          "[calibration]") {
  const std::vector<double> answer = {7.0e9, 0.345, 150e6}, start = {6.0e9, 0.35, 140e6};
  SecantOptions options = synthetic_options();
  options.upper[2] = 1e9;
  options.tolerance = {1e-3, 1e-3, 1e-3};
  options.difference_step = 0.02;
  int evaluations = 0;
  const CalibrationModel model = [&](const std::vector<double>& p, CalibrationIteration& it) {
    ++evaluations;
    it.stage = "steep";
    return steep_specimen(p);
  };
  const auto state = solve_secant(model, start, steep_specimen(answer), options);
  REQUIRE(state.converged);
  // 1e-3 on the targets pins phi_B (slope 8 on E0 / E) to about 1e-4 and E*, sigma_t to ~2e-3.
  for (std::size_t j = 0; j < answer.size(); ++j) CHECK(state.parameters[j] == Approx(answer[j]).epsilon(5e-3));
  // 1 start + 3 differences + a few Newton steps on an almost log-linear model.
  CHECK(evaluations <= 10);
  // The measured sensitivities are the model's exponents, not the prior's.
  CHECK(state.sensitivity[0 * 3 + 1] == Approx(10.0).epsilon(0.05));
  CHECK(state.sensitivity[2 * 3 + 1] == Approx(17.0).epsilon(0.05));
}

TEST_CASE("space mapping drives a cheap model to the targets scaled by full / cheap and verifies on the full one",
          "[calibration]") {
  // The full specimen differs from the small one by factors that drift with phi_B, so that one
  // ratio at the start is not enough: the mapping must be measured again.
  const auto full = [](const std::vector<double>& p) {
    auto v = synthetic_specimen(p);
    const double drift = std::pow(p[1] / 0.42, 0.3);
    v[0] *= 1.21 * drift;
    v[1] *= 1.56 * drift;
    v[2] *= 1.26;
    return v;
  };
  SecantOptions options = synthetic_options();
  options.tolerance = {1e-3, 1e-3, 1e-3};
  int cheap_runs = 0, full_runs = 0, mappings = 0;
  const CalibrationModel cheap_model = [&](const std::vector<double>& p, CalibrationIteration& it) {
    ++cheap_runs;
    it.stage = "small";
    return synthetic_specimen(p);
  };
  const CalibrationModel full_model = [&](const std::vector<double>& p, CalibrationIteration& it) {
    ++full_runs;
    it.stage = "full";
    return full(p);
  };
  const auto targets = full(kTrue);
  const auto state = solve_mapped(cheap_model, full_model, kStart, targets, options, 60, 6, {}, {},
                                  [&](const std::vector<double>&) { ++mappings; });
  REQUIRE(state.converged);
  CHECK(state.history.back().stage == "full");
  const auto reached = full(state.parameters);
  for (std::size_t i = 0; i < targets.size(); ++i) CHECK(reached[i] == Approx(targets[i]).epsilon(1e-3));
  // The drift needs more than one mapping, and each full evaluation but the last is followed by one.
  CHECK(full_runs >= 2);
  CHECK(full_runs <= 4);
  CHECK(mappings == full_runs - 1);
  CHECK(state.history.size() == static_cast<std::size_t>(cheap_runs + full_runs));
}

TEST_CASE("each parameter is paired with its main target: E* with E, phi_B with E0, sigma_t with the UCS",
          "[calibration]") {
  // phi_B moves the UCS most (2.8), but the pairing that pairs every parameter puts it on E0.
  const auto pairs = main_targets(synthetic_options().prior, 3, 3);
  CHECK(pairs == std::vector<int>{0, 1, 2});
}

TEST_CASE("a target out of reach within the bounds stops the solver with a reason, not converged", "[calibration]") {
  SecantOptions options = synthetic_options();
  options.upper[1] = 0.3;  // the answer needs phi_B = 0.42
  options.max_evaluations = 15;
  int evaluations = 0;
  const auto state = solve_secant(synthetic_model(evaluations), kStart, synthetic_specimen(kTrue), options);
  CHECK_FALSE(state.converged);
  CHECK_FALSE(state.stop_reason.empty());
  CHECK(evaluations <= 15);
}

TEST_CASE("a targets file gives targets, tolerances, free parameters, ties, specimen and budget", "[calibration]") {
  const auto spec = parse_calibration(kGoodTargets, "targets.toml");
  REQUIRE(spec.targets.size() == 4);
  CHECK(spec.targets[0].quantity == "ucs");
  CHECK(spec.targets[0].tolerance == 0.05);  // the default
  CHECK(spec.targets[2].quantity == "initial_modulus");
  CHECK(spec.targets[2].tolerance == 0.08);
  CHECK(spec.targets[3].quantity == "peak");
  CHECK(spec.targets[3].confining_stress == 3e6);
  CHECK(spec.targets[3].label() == "peak@3MPa");
  REQUIRE(spec.free.size() == 3);
  CHECK(spec.free[0].start == 3e9);
  CHECK(std::isnan(spec.free[1].start));
  CHECK(spec.cohesion_ratio == 2.0);
  CHECK(spec.gap_formula);
  CHECK(spec.particles_along_axis == 143);
  CHECK(spec.small_width == 0.025);
  CHECK(spec.max_runs == 12);
  CHECK(spec.max_minutes == 90);
  CHECK(spec.scene_overrides == std::vector<std::string>{"output.sample_interval=100"});
}

TEST_CASE("bad targets name the key, the value and what is allowed", "[calibration]") {
  auto check = [](const std::string& text, const std::vector<std::string>& parts) {
    const std::string message = error_of(text);
    INFO(message);
    REQUIRE_FALSE(message.empty());
    for (const auto& part : parts) CHECK(message.find(part) != std::string::npos);
  };
  check(with("ucs = 8.9e6", "ucs = -8.9e6"), {"targets.toml:6:", "targets.ucs", "-8.9e+06", "> 0"});
  check(with("min = 0.2\nmax = 1.0", "min = 0.8\nmax = 0.4"), {"free[1].max", "0.4", "greater than", "0.8"});
  check(with("min = 0.2\nmax = 1.0", "min = 0.2\nmax = 1.5"), {"free[1].max", "1.5", "(0, 1]"});
  check(with("min = 1e6\nmax = 1e8", "min = 0\nmax = 1e8"), {"free[2].min", "logarithms"});
  check(with("start = 3e9", "start = 3e10"), {"free[0].start", "within [min, max]"});
  check(with("ucs = 8.9e6", "usc = 8.9e6"), {"targets.usc", "unknown key", "ucs"});
  check(with("key = \"flat_joint.bonded_fraction\"", "key = \"flat_joint.bonded\""),
        {"free[1].key", "flat_joint.bonded", "one of", "flat_joint.bonded_fraction"});
  check(with("cohesion_ratio = 2.0", "cohesion_ratio = 0"), {"ties.cohesion_ratio", "> 0"});
  check(with("runs = 12", "runs = 0"), {"budget.runs", "0"});
  check(with("minutes = 90", "minutes = 90\n[method]\nseeds = 0"), {"method.seeds", "0", "integer in [1,"});
  check(with("minutes = 90", "minutes = 90\n[method]\ndifference_step = 0.5"), {"method.difference_step", "0.5", "[0, 0.3]"});
  check(with("peak = [{ confining_stress = 3e6, value = 18e6 }]", "peak = [{ confining_stress = 3e6, value = 2e6 }]"),
        {"value", "confining stress"});
  check(with("initial_modulus = { value = 342e6, tolerance = 0.08 }", "modulus_ratio = 0.35\ninitial_modulus = 3e8"),
        {"modulus_ratio", "not both"});
}

TEST_CASE("fjdem calibrate with a bad targets file exits 2 with a one-line error", "[calibration][cli]") {
  const auto file = write_file("bad_targets.toml", with("ucs = 8.9e6", "ucs = -8.9e6"));
  const auto r = fjdem::testing::run_command(std::string(FJDEM_BINARY) + " calibrate " + file.string());
  CHECK(r.code == 2);
  CHECK(r.output.find("targets.ucs = -8.9e+06") != std::string::npos);
  CHECK(std::count(r.output.begin(), r.output.end(), '\n') == 1);
}

TEST_CASE("the g0 formula gives the reference's 2D gap, and a lattice column counts its particles", "[calibration]") {
  // reference-data.md: eps0 2.45e-3, L 0.1 m, n 143, phi_B 0.92 -> 2.16e-5 m (scenes/ucs_2d_redbed.toml).
  CHECK(gap_from_compaction_strain(2.45e-3, 0.1, 143, 0.92) == Approx(2.16e-5).epsilon(2e-3));
  CHECK(gap_from_compaction_strain(2.45e-3, 0.1, 143, 1.0) == 0.0);  // no gapped joints
  // A square lattice of touching disks, 10 columns x 20 rows of radius 1 mm: 20 along the axis.
  std::vector<double> radius(200, 1e-3);
  CHECK(particles_along_axis(2, radius, 0.02, 0, 0.04, "rectangle") == Approx(20.0).epsilon(1e-12));
}

TEST_CASE("a calibration fragment becomes --set overrides that a scene accepts", "[calibration]") {
  const auto fragment = write_file("fragment.toml",
                                   "# result\n[material]\neffective_modulus = 3.1e9\n[flat_joint]\nbonded_fraction = 0.45\n"
                                   "gap = 3.2e-6\n");
  const auto overrides = fragment_overrides(fragment.string());
  REQUIRE(overrides.size() == 3);
  const Scene scene = parse_scene("[flat_joint]\nenabled = true\n", "scene.toml", overrides);
  CHECK(scene.material.effective_modulus == 3.1e9);
  CHECK(scene.flat_joint.bonded_fraction == 0.45);
  CHECK(scene.flat_joint.gap == 3.2e-6);

  // --start-from: the free parameters start where the fragment left them; the tie (gap) and the
  // parameter it does not set (sigma_t) keep theirs; a value out of bounds is refused.
  CalibrationSpec spec = parse_calibration(kGoodTargets, "targets.toml");
  start_from_fragment(spec, fragment.string());
  CHECK(spec.free[0].start == 3.1e9);
  CHECK(spec.free[1].start == 0.45);
  CHECK(std::isnan(spec.free[2].start));
  const auto outside = write_file("fragment_outside.toml", "[material]\neffective_modulus = 3.1e10\n");
  CHECK_THROWS_AS(start_from_fragment(spec, outside.string()), InputError);
}

namespace {

// A small fully bonded square; the Brazilian runs load the disc cut from it.
Scene brazilian_scene(double tensile_strength) {
  Scene s;
  s.dimension = 2;
  s.seed = 3;
  s.specimen.width = s.specimen.height = 0.008;
  s.specimen.mean_radius = 0.25e-3;
  s.specimen.porosity = 0.19;
  s.material.effective_modulus = 2e9;
  s.flat_joint.enabled = true;
  s.flat_joint.bonded_fraction = 1.0;  // no gaps: the response is homogeneous in the strengths
  s.flat_joint.tensile_strength = tensile_strength;
  s.flat_joint.cohesion = 2.0 * tensile_strength;
  s.damping.local = 0.7;
  s.loading.mode = "brazilian";
  s.loading.platen_speed = 0.02;
  s.loading.max_axial_strain = 0.02;
  s.output.sample_interval = 50;
  s.output.file = fjdem::testing::scratch("brazilian.h5").string();
  return s;
}

}  // namespace

TEST_CASE("a Brazilian disc fails at a positive tensile strength proportional to the bond strengths",
          "[calibration][brazilian]") {
  RunOptions options;
  options.quiet = true;
  RunOptions packing = options;
  packing.pack_only = true;
  packing.output = fjdem::testing::scratch("brazilian_pack.h5").string();
  const RunSummary packed = run_scene(brazilian_scene(3e6), packing);
  auto strength = [&](double tensile_strength, RunSummary& summary) {
    Scene s = brazilian_scene(tensile_strength);
    s.specimen.load_from = packing.output;
    summary = run_scene(s, options);
    return summary.peak_stress;
  };
  RunSummary one_run, two_run;
  const double one = strength(3e6, one_run), two = strength(6e6, two_run);
  // The disc is cut from the square: fewer particles, and it breaks by bond failures.
  CHECK(one_run.particles < packed.particles);
  CHECK(one_run.tension_cracks + one_run.shear_cracks > 0);
  // 2F / (pi D t) at the peak is positive, and below the bond tensile strength: the disc fails
  // when the most loaded bonds across the diameter reach it, with the load carried by few of them.
  CHECK(one > 0.0);
  CHECK(one < 3e6);
  // With every joint bonded and no gaps, the quasi-static problem is homogeneous of degree one in
  // the strengths (linear contacts, Coulomb friction, strength limits linear in sigma_t and c):
  // doubled strengths double the failure load. What is left is inertia: at the same platen
  // speed the stronger disc is loaded twice as long, a rate effect of a few percent; 10 % allows it.
  CHECK(two / one == Approx(2.0).epsilon(0.10));
}
