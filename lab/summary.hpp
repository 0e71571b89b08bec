// The end-of-run summary of a laboratory test and its text: the table `fjdem run` prints, and
// the peak strengths of a confinement series with their Mohr-Coulomb fit.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "analysis/bvalue.hpp"
#include "analysis/curve.hpp"
#include "analysis/fabric.hpp"
#include "lab/membrane_summary.hpp"

namespace fjdem {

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
  // A run over several processes, at its end: the ranks' ghosts and listed pairs (a rank's work
  // a step), the most on one rank against the mean: the load imbalance (docs/scaling.md).
  struct Ranks {
    int count = 1;
    double most_ghosts = 0, mean_ghosts = 0, most_pairs = 0, mean_pairs = 0;
  } ranks;
  std::string checkpoint_file;
  std::uint64_t checkpoint_bytes = 0;  // of the last checkpoint this process wrote (0: none)
  double checkpoint_seconds = 0;       // its write time, s
  // Host<->device traffic of the loading stage run by this process (core/transfer.hpp): read-backs
  // of reductions and copies each way, over loading_steps steps.
  long loading_steps = 0, loading_readbacks = 0, loading_copies_to_host = 0, loading_copies_to_device = 0;
};

std::string format_summary(const RunSummary& summary);
// Peak strengths of a confinement series and their Mohr-Coulomb fit.
std::string format_series(const std::vector<RunSummary>& runs);

}  // namespace fjdem
