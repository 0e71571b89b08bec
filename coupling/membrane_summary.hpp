// What the run summary reports about the membrane and the virtual DIC (coupling/laboratory_coupling.hpp).
#pragma once
#include <string>
#include <vector>

namespace fjdem {

struct MembraneCounters {
  long coupling_steps = 0;
  long uploads = 0;         // host->device copies of node positions and velocities
  long downloads = 0;       // device->host copies of nodal forces
  long rebuilds = 0;        // rebuilds of the candidate lists
  long rebuild_copies = 0;  // copies those made (facet bins up, counts and flags down)
  long substeps = 0;        // FEM sub-steps in all
  double mass_scale = 1.0;  // largest node mass / its physical mass (docs/membrane.md)
  // Wall-clock seconds (kernels fenced): FEM, facet contacts, gather + copies, rebuilds.
  double seconds_fem = 0, seconds_contact = 0, seconds_exchange = 0, seconds_rebuild = 0;
  double seconds() const { return seconds_fem + seconds_contact + seconds_exchange + seconds_rebuild; }
};

// One damage stage (core/analysis.hpp) against the DIC strain-variance series.
struct DicStageCheck {
  std::string name;
  double strain_from = 0, strain_to = 0;
  double deviation_from = 0, deviation_to = 0;  // S at the stage's ends (linear interpolation)
  double growth_rate = 0;                       // (S_to - S_from) / (strain_to - strain_from)
  double log_growth_rate = 0;                   // ln(S_to / S_from) / (strain_to - strain_from)
  int sample_to = -1;                           // the DIC evaluation nearest the stage's end
};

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
