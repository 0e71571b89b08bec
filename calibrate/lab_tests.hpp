// The laboratory side of `fjdem calibrate`: the tests that the targets need, what each run
// measured, the scaling laws that the solver starts from, and how parameters are written to the
// runs. (The g0 formula and the particle count along the axis are in calibrate/calibration.hpp.)
#pragma once
#include <string>
#include <vector>

#include "calibrate/calibration.hpp"

namespace fjdem::detail {

// One laboratory test that the targets need.
struct LabTest {
  std::string name;                    // ucs | brazilian | triaxial_<sigma3 MPa>
  std::vector<std::string> overrides;  // its loading keys
};

// The tests of one evaluation, each once, in the order of the targets.
std::vector<LabTest> tests_for(const std::vector<CalibrationTarget>& targets);

// The name of the test that measures a target.
std::string test_of(const CalibrationTarget& t);

// The measured value of a target from its test's /curve_analysis row (docs/output.md), read
// from the child's HDF5 file at full precision; NaN when the run did not give it.
double measured_value(const CalibrationTarget& t, const std::string& run_file);

// Prior sensitivity d ln(target) / d ln(parameter), from the scaling laws (sources at the
// definition); cohesion_tied: ties.cohesion_ratio holds c at a fixed ratio to sigma_t.
double prior_sensitivity(const CalibrationTarget& target, const std::string& key, bool cohesion_tied);

// The shortest text that reads back to the same double (the runs and the fragment agree).
std::string real_text(double v);

// Parameters are rounded to 6 significant digits, so that the table, the log and the fragment
// hold what was run.
double rounded(double v);

}  // namespace fjdem::detail
