// A laboratory test from a scene: pack (or load) the specimen, then confine it isotropically and
// drive the platens (spec: specimen-and-loading.md, Loading), writing the time series.
#pragma once
#include <string>
#include <vector>

#include "output.hpp"
#include "scene.hpp"

namespace fjdem {

struct RunOptions {
  std::string output;  // overrides output.file when not empty
  bool quiet = false;
  bool pack_only = false;  // stop after packing (fjdem pack)
};

// What the end-of-run table shows.
struct RunSummary {
  int dimension = 2;
  std::string output_file;
  std::size_t particles = 0;
  double porosity = 0, coordination = 0, locked_in_stress = 0, mean_overlap_ratio = 0;
  int floaters_removed = 0;
  double dt = 0, critical_dt = 0;
  long steps = 0;
  double simulated_time = 0, wall_seconds = 0;
  std::string mode;
  double confining_stress = 0;
  double peak_stress = 0;      // axial stress at peak, Pa
  double strain_at_peak = 0;
  double secant_modulus = 0;   // E at 50 % of peak, Pa
  double final_axial_strain = 0;
  double max_unbalanced_ratio = 0;
  int quasi_static_warnings = 0;
  std::string stop_reason;
  double energy_error = 0;     // relative to the work done
};

RunSummary run_scene(const Scene& scene, const RunOptions& options);

// The columns of the time_series table, in order.
const std::vector<std::string>& time_series_columns();

std::string format_summary(const RunSummary& summary);

}  // namespace fjdem
