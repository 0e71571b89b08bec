// Automatic calibration of micro-parameters to laboratory targets (spec: calibration.md;
// docs/calibration.md). Two layers:
//   - solve_secant: a Broyden / secant solver on logarithms, independent of DEM, that drives any
//     model (a function from free parameters to measured targets) to its targets;
//   - calibrate: the DEM model behind it. Each evaluation runs the laboratory tests that the
//     targets need (UCS, triaxial at a confinement, Brazilian) as `fjdem run` child processes in
//     parallel, first on a small specimen, then on the full one for verification.
#pragma once
#include <functional>
#include <limits>
#include <string>
#include <vector>

namespace fjdem {

// ---- Targets file --------------------------------------------------------------------------

// One laboratory target. `quantity` is one of target_quantities().
struct CalibrationTarget {
  std::string quantity;          // ucs | modulus | initial_modulus | modulus_ratio | peak | brazilian | poisson_ratio
  double value = 0;              // Pa, or dimensionless for modulus_ratio (E0/E) and poisson_ratio
  double tolerance = 0.05;       // relative
  double confining_stress = 0;   // Pa, `peak` targets: sigma1 at the peak of a triaxial test at sigma3
  std::string label() const;     // "ucs", "peak@3MPa", ...
};

// A micro-parameter the calibration may change, within [lower, upper].
struct FreeParameter {
  std::string key;  // scene key, one of calibration_parameter_keys()
  double lower = 0, upper = 0;
  double start = std::numeric_limits<double>::quiet_NaN();  // NaN: the base scene's value
};

struct CalibrationSpec {
  std::string source_name;                 // the targets file
  std::string scene;                       // base scene path (relative to the targets file's folder)
  std::vector<std::string> scene_overrides;  // "key=value", applied to the base scene first
  std::vector<CalibrationTarget> targets;
  std::vector<FreeParameter> free;

  // Ties. cohesion_ratio > 0: flat_joint.cohesion = cohesion_ratio * flat_joint.tensile_strength.
  double cohesion_ratio = 0;
  // gap_formula: flat_joint.gap = eps0 L / ((n - 1)(1 - phi_B)) (reference-data.md), with L the
  // full specimen's height and n its particles along the axis (0: counted on the packing).
  bool gap_formula = false;
  double compaction_strain = 2.45e-3;
  double particles_along_axis = 0;

  // Specimens: packed files reused with specimen.load_from ("" = packed once by calibrate).
  std::string full_specimen, small_specimen;
  double small_width = 0, small_height = 0;  // m; 0 = no small stage (every step on the full one)

  // Budget and method.
  int max_runs = 40;              // laboratory runs in all (each test of each iteration counts)
  double max_minutes = 600;       // wall clock
  int small_iterations = 10;      // most evaluations on the small specimen, in all
  int full_iterations = 3;        // most evaluations on the full specimen, the start included
  double difference_step = 0;     // > 0: sensitivities measured by differences of this size in ln p
  int seeds = 1;                  // each evaluation: the mean over this many draws of the bonds (seed, seed + 1, ...)
  std::string update = "broyden"; // broyden | secant
  double max_step_factor = 2.0;   // a parameter changes by at most this factor per step
  int jobs = 0;                   // runs at once; 0 = as many as the tests of one iteration, up to the cores
  int threads_per_run = 0;        // OMP_NUM_THREADS of each run; 0 = cores / jobs

  std::string output = "calibration";  // prefix: <output>_log.csv, <output>_fragment.toml, <output>_runs/
  double checkpoint_minutes = 10;       // each run checkpoints this often (wall clock; 0 = only when stopped)
};

// The allowed target quantities and free-parameter keys (for error messages and docs).
const std::vector<std::string>& target_quantities();
const std::vector<std::string>& calibration_parameter_keys();

// Parses a targets file; every bad value is a fjdem::InputError naming the key, the value and
// what is allowed. Paths stay as written (calibrate resolves them against the file's folder).
CalibrationSpec parse_calibration(const std::string& text, const std::string& source_name);
CalibrationSpec load_calibration(const std::string& path);

// ---- The solver ----------------------------------------------------------------------------

// One evaluation of the model.
struct CalibrationIteration {
  int index = 0;                   // 1, 2, ...
  std::string stage;               // "small", "full", or a test's own name
  std::vector<double> parameters;  // free parameters, in order
  std::vector<double> measured;    // one per target; empty when the evaluation failed
  std::vector<double> errors;      // measured / target - 1
  std::vector<double> spread;      // relative standard deviation over the seeds (DEM model, seeds > 1)
  bool within_tolerance = false;
  double seconds = 0;
  int runs = 0;                    // laboratory runs it took
};

struct SecantOptions {
  std::vector<double> lower, upper;  // bounds of the parameters (> 0: the solver works on logs)
  std::vector<double> tolerance;     // relative, per target
  // Prior sensitivities d ln(target_i) / d ln(parameter_j), targets x parameters, row-major:
  // the scaling laws the first step uses.
  std::vector<double> prior;
  int max_evaluations = 10;
  bool broyden = true;               // false: secant on each parameter's main target only
  double max_step_factor = 2.0;
  // > 0: the first sensitivities are measured at the start by forward differences of this size
  // in ln p (one evaluation per parameter) instead of taken from the prior.
  double difference_step = 0;
  // When given, the measurement at the start, taken elsewhere: the start is not evaluated again.
  std::vector<double> start_measured;
};

// The model: parameters -> measured targets (empty: the evaluation failed; the solver then
// halves its step). `iteration` gets the stage name and timing filled by the caller's model.
using CalibrationModel = std::function<std::vector<double>(const std::vector<double>& parameters, CalibrationIteration& iteration)>;

// What the solver carries from one stage to the next (small specimen -> full specimen).
struct SecantState {
  std::vector<double> sensitivity;  // current d ln(target) / d ln(parameter), row-major
  std::vector<CalibrationIteration> history;
  bool converged = false;
  std::vector<double> parameters;   // the best point: converged, else the smallest weighted error
  std::string stop_reason;
};

// Drives `model` from `start` toward `targets`: steps solve J dlnp = -r (least squares when the
// targets outnumber the parameters, weighted by 1/tolerance) on r = ln(measured/target), capped
// at max_step_factor and clipped to the bounds; J starts at the prior (or state.sensitivity when
// given) and is updated after each step by Broyden's rank-one update (broyden) or, per
// parameter, by the secant through the last two points along its main target (secant).
// A trust region guards noisy models: a step whose misfit (|r / tolerance|) exceeds 1.5 x the
// best point's sends the next step from the best point with half the reach; a better point
// widens the reach again, up to max_step_factor.
// `on_iteration` sees each evaluation. `check_budget` returns a reason to stop, or "".
SecantState solve_secant(const CalibrationModel& model, const std::vector<double>& start,
                         const std::vector<double>& targets, const SecantOptions& options,
                         const std::function<void(const CalibrationIteration&)>& on_iteration = {},
                         const std::function<std::string()>& check_budget = {}, SecantState state = {});

// Space mapping between a cheap model and the one that counts (a small and a full specimen): the
// full model is evaluated at the start, the cheap one there too, and the ratio full / cheap of
// each target scales the targets the cheap model is driven to (solve_secant, at half the
// tolerance). Its best point is then evaluated on the full model; while a target misses there,
// the ratio is measured again at that point and the cheap stage goes on, carrying J.
// `cheap_evaluations` and `full_evaluations` bound the evaluations of each model in all.
SecantState solve_mapped(const CalibrationModel& cheap, const CalibrationModel& full, const std::vector<double>& start,
                         const std::vector<double>& targets, const SecantOptions& options, int cheap_evaluations,
                         int full_evaluations, const std::function<void(const CalibrationIteration&)>& on_iteration = {},
                         const std::function<std::string()>& check_budget = {},
                         const std::function<void(const std::vector<double>& ratio)>& on_mapping = {});

// The main target of each parameter (-1: none): distinct targets, as many pairs as the nonzero
// prior sensitivities allow, and among those the largest product of |sensitivity|.
std::vector<int> main_targets(const std::vector<double>& prior, int targets, int parameters);

// ---- The DEM calibration -------------------------------------------------------------------

struct CalibrateOptions {
  std::string executable;  // the fjdem binary the runs use; "" = this process's own
  bool quiet = false;      // no progress line
  bool check_only = false; // validate the targets against the scene, print the plan, run nothing
  // Go on with a calibration that was stopped (signal, kill, power cut): the packs and runs that
  // finished with the same arguments are read, not run again, and runs that checkpointed restart
  // from their checkpoint. The solver sees the same numbers, so it takes the same path.
  bool resume = false;
};

struct CalibrationResult {
  bool converged = false;  // every target within tolerance on the full specimen
  std::vector<std::string> keys;   // every parameter written to the fragment
  std::vector<double> values;
  std::vector<CalibrationIteration> iterations;
  int runs = 0;
  double minutes = 0;
  std::string log_file, fragment_file;
  std::string stop_reason;
};

// Runs the calibration of a targets file; prints a table row per iteration to stdout.
CalibrationResult calibrate(const CalibrationSpec& spec, const CalibrateOptions& options);

// g0 = eps0 L / ((n - 1)(1 - phi_B)), reference-data.md; 0 when phi_B = 1 (no gapped joints).
double gap_from_compaction_strain(double compaction_strain, double length, double particles_along_axis,
                                  double bonded_fraction);

// Mean number of particles along the loading axis of a packed specimen: the mean count of
// particles that a line parallel to the axis crosses (2 x mean radius x number density in 2D,
// pi x mean r^2 x number density per unit length in 3D), times the height.
double particles_along_axis(int dimension, const std::vector<double>& radius, double width, double depth,
                            double height, const std::string& shape);

// Starts the free parameters of `spec` at the values a fragment gives them (a previous
// calibration's result, `fjdem calibrate --start-from`); a value outside a parameter's bounds is
// an InputError. Parameters the fragment does not set keep their start.
void start_from_fragment(CalibrationSpec& spec, const std::string& fragment);

// The scene keys of a fragment file (TOML tables) as "--set key=value" strings, so that
// `fjdem run SCENE --set-file FRAGMENT` applies a calibration result.
std::vector<std::string> fragment_overrides(const std::string& path);

}  // namespace fjdem
