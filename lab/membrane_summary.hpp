// What the run summary reports about the membrane and the virtual DIC (lab/laboratory_surface.hpp).
#pragma once
#include <string>
#include <vector>

#include "analysis/dic_stages.hpp"
#include "coupling/membrane_counters.hpp"

namespace fjdem {

struct MembraneRunSummary {
  bool membrane = false;
  int nodes = 0, elements = 0;
  double pressure = 0;                 // applied on the membrane, Pa
  double confined_pressure = 0;        // mean contact pressure at the end of the isotropic stage, Pa
  double loading_pressure_mean = 0;    // its mean over the loading samples, Pa
  double loading_pressure_min = 0, loading_pressure_max = 0;
  MembraneCounters counters;
  double stage_seconds = 0;            // wall-clock from the attach to the end of loading

  bool dic = false;
  std::string dic_points_on;           // "membrane nodes" or "particle grid"
  std::string dic_scalar;
  int dic_points = 0;
  long dic_evaluations = 0, dic_frames = 0, dic_particle_copies = 0;
  std::vector<DicStageCheck> stages;
};

std::string format_membrane_summary(const MembraneRunSummary& s);

}  // namespace fjdem
