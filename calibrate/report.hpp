// What `fjdem calibrate` shows and writes: the progress line, the plan of --check and the table
// of iterations on the terminal, the CSV log and the fragment (docs/calibration.md).
#pragma once
#include <chrono>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "calibrate/calibration.hpp"
#include "calibrate/lab_tests.hpp"

namespace fjdem::detail {

// The scene keys a point sets, with their values: the free parameters and what is tied to them.
using SceneValues = std::vector<std::pair<std::string, double>>;

// A calibration's set-up, as the driver finds it before the first run and the report shows it.
struct CalibrationSetup {
  std::string scene_path, log_file, fragment_file;
  std::string full_specimen, small_specimen;         // packed files; no small one: ""
  std::size_t full_particles = 0, small_particles = 0;
  double axis_length = 0, particles_along_axis = 0;  // L and n of the g0 formula
  std::vector<LabTest> tests;                        // of each evaluation
  int jobs = 1, threads = 1;                         // runs at once, threads of each
  long base_seed = 1;
  bool element_bonding = false;  // base scene: flat_joint.bonding = "element"
};

class CalibrationReport {
 public:
  // terminal: a progress line on stderr while runs go (stderr a terminal, not --quiet).
  CalibrationReport(const CalibrationSpec& spec, const CalibrationSetup& setup, bool terminal);

  double minutes() const;  // since the start, with the time of the invocations before a resume
  void add_earlier_seconds(double seconds) { earlier_seconds_ += seconds; }
  void status(const std::string& what, int running) const;
  void clear_status() const;

  // `fjdem calibrate --check`: what would run, the scaling-law sensitivities and the pairing.
  void print_plan(int dimension, const std::vector<double>& start) const;
  void print_header() const;
  // The small-to-full factors of the space mapping, and the targets the small stage now aims at.
  void print_mapping(const std::vector<double>& ratio) const;
  // The log's header; `keys`: the scene keys that each row gives.
  void open_log(const SceneValues& keys) const;
  // An iteration's row of the table and of the log; `values`: the scene keys of its point.
  void record(const CalibrationIteration& it, const SceneValues& values) const;
  void write_fragment(const CalibrationResult& result, const CalibrationIteration* verified) const;

 private:
  const CalibrationSpec& spec_;
  const CalibrationSetup& setup_;
  bool terminal_;
  std::chrono::steady_clock::time_point start_time_;
  double earlier_seconds_ = 0;
};

}  // namespace fjdem::detail
