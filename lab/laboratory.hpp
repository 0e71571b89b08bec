// A laboratory test from a scene: pack (or load) the specimen, install flat joints, confine it
// isotropically and drive the platens (spec: specimen-and-loading.md, Loading), writing the
// time series and the crack catalogue, and analysing the curve at the end.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "analysis/curve.hpp"
#include "lab/membrane_summary.hpp"
#include "analysis/bvalue.hpp"
#include "analysis/fabric.hpp"
#include "io/output.hpp"
#include "io/scene.hpp"

namespace fjdem {

struct RunOptions {
  std::string output;  // overrides output.file when not empty
  bool quiet = false;
  bool pack_only = false;  // stop after packing (fjdem pack)
  std::string restart;     // a checkpoint to go on from (fjdem run --restart, docs/checkpoint.md)
};

// What the end-of-run table shows.
struct RunSummary {
  int dimension = 2;
  std::string output_file;
  std::string mode;
  std::size_t particles = 0;
  double porosity = 0, porosity_target = 0, coordination = 0, locked_in_stress = 0, mean_overlap_ratio = 0;
  int floaters_removed = 0;
  int joints = 0, bonded_joints = 0;  // installed
  long bonds_intact = 0, bonds_installed = 0;  // bonded elements
  long tension_cracks = 0, shear_cracks = 0;
  double first_crack_strain = -1;  // axial strain of the first crack in the loading stage
  double dt = 0, critical_dt = 0;
  long steps = 0;
  double simulated_time = 0, wall_seconds = 0;
  double confining_stress = 0;
  double peak_stress = 0;  // axial stress sigma1 at the peak deviator, Pa
  double final_axial_strain = 0;
  double max_unbalanced_ratio = 0;
  int quasi_static_warnings = 0;
  std::string stop_reason;
  double energy_error = 0;  // relative to the work done
  CurveAnalysis curve;
  FabricTrace fabric;  // a (and b) at the start of loading, the peak and the end, when fabric is on
  AeStatistics acoustic_emission;  // the catalogue's statistics, when acoustic emission is on
  MembraneRunSummary membrane_dic;  // the membrane and the virtual DIC, when the scene has them
  long restarted_from_step = -1;   // the checkpoint's step, when the run went on from one
  std::string checkpoint_file;
  std::uint64_t checkpoint_bytes = 0;  // of the last checkpoint this process wrote (0: none)
  double checkpoint_seconds = 0;       // its write time, s
};

RunSummary run_scene(const Scene& scene, const RunOptions& options);

// Runs the scene once per value of `key` (e.g. loading.confining_stress), packing once; prints
// nothing, returns the summaries in order. Outputs go to <stem>_<k>.h5.
std::vector<RunSummary> run_series(const Scene& scene, const std::string& key, const std::vector<std::string>& values,
                                   const RunOptions& options);

// The columns of the time_series and cracks tables, in order.
const std::vector<std::string>& time_series_columns();
const std::vector<std::string>& crack_columns();
// The tables written at the end of the loading stage (docs/output.md): one row of the curve
// analysis, one row per damage stage.
const std::vector<std::string>& curve_analysis_columns();
const std::vector<std::string>& damage_stage_columns();

std::string format_summary(const RunSummary& summary);
// Peak strengths of a confinement series and their Mohr-Coulomb fit.
std::string format_series(const std::vector<RunSummary>& runs);

}  // namespace fjdem
