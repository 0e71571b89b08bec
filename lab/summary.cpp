#include "lab/summary.hpp"

#include <cstdio>
#include <sstream>

#include "core/fabric_sums.hpp"

namespace fjdem {

namespace {

void row(std::ostringstream& o, const char* name, const char* fmt, double value) {
  char line[256];
  std::snprintf(line, sizeof line, "  %-32s ", name);
  o << line;
  std::snprintf(line, sizeof line, fmt, value);
  o << line << "\n";
}

// Fabric anisotropy through the test (docs/fabric.md): a (3D: and b) per class of contacts.
std::string format_fabric_trace(const FabricTrace& f, int dimension) {
  std::ostringstream o;
  char line[256];
  std::snprintf(line, sizeof line, "  fabric (start / peak / end; axial strain %.4g / %.4g / %.4g):\n",
                f.start.axial_strain, f.peak.axial_strain, f.end.axial_strain);
  o << line;
  for (int c : {kAllContacts, kBondedContacts, kUnbondedContacts}) {
    std::snprintf(line, sizeof line, "    %-9s a %7.4f / %7.4f / %7.4f", fabric_class_name(c), f.start.a[c], f.peak.a[c],
                  f.end.a[c]);
    o << line;
    if (dimension == 3) {
      std::snprintf(line, sizeof line, "   b %7.4f / %7.4f / %7.4f", f.start.b[c], f.peak.b[c], f.end.b[c]);
      o << line;
    }
    o << "\n";
  }
  return o.str();
}

}  // namespace

std::string format_summary(const RunSummary& s) {
  std::ostringstream o;
  o << "fjdem summary (" << s.dimension << "D, " << s.mode << ")\n";
  row(o, "particles", "%.0f", static_cast<double>(s.particles));
  row(o, "porosity", "%.4f", s.porosity);
  row(o, "porosity target", "%.4f", s.porosity_target);
  row(o, "coordination number", "%.3f", s.coordination);
  row(o, "locked-in stress [MPa]", "%.4g", s.locked_in_stress / 1e6);
  row(o, "mean overlap / mean radius", "%.3g", s.mean_overlap_ratio);
  if (s.floaters_removed > 0) row(o, "floaters removed", "%.0f", s.floaters_removed);
  if (s.joints > 0) {
    row(o, "flat joints installed", "%.0f", s.joints);
    row(o, "  of which bonded", "%.0f", s.bonded_joints);
    row(o, "bonded elements: installed", "%.0f", static_cast<double>(s.bonds_installed));
    row(o, "bonded elements: intact at end", "%.0f", static_cast<double>(s.bonds_intact));
  }
  row(o, "time step [s]", "%.4g", s.dt);
  row(o, "critical time step [s]", "%.4g", s.critical_dt);
  row(o, "steps (after packing)", "%.0f", static_cast<double>(s.steps));
  row(o, "simulated time [s]", "%.4g", s.simulated_time);
  if (s.mode == "uniaxial" || s.mode == "triaxial") {
    const auto& c = s.curve;
    row(o, "confining stress [MPa]", "%.4g", s.confining_stress / 1e6);
    row(o, "peak axial stress [MPa]", "%.4g", s.peak_stress / 1e6);
    row(o, "peak deviator [MPa]", "%.4g", c.peak / 1e6);
    row(o, "axial strain at peak", "%.4g", c.strain_at_peak);
    row(o, "E (tangent, 40-60% peak) [MPa]", "%.4g", c.modulus / 1e6);
    row(o, "E0 (compaction stage) [MPa]", "%.4g", c.initial_modulus / 1e6);
    row(o, "E / E0", "%.3f", c.initial_modulus > 0 ? c.modulus / c.initial_modulus : 0.0);
    row(o, "compaction strain", "%.4g", c.compaction_strain);
    row(o, "Poisson ratio", "%.3f", c.poisson_ratio);
    row(o, "crack initiation stress [MPa]", "%.4g", c.crack_initiation_stress / 1e6);
    row(o, "crack damage stress [MPa]", "%.4g", c.crack_damage_stress / 1e6);
    row(o, "tension cracks", "%.0f", static_cast<double>(s.tension_cracks));
    row(o, "shear cracks", "%.0f", static_cast<double>(s.shear_cracks));
    if (s.acoustic_emission.enabled) o << format_ae_summary(s.acoustic_emission);
    row(o, "axial strain at first crack", "%.4g", s.first_crack_strain);
    row(o, "final axial strain", "%.4g", s.final_axial_strain);
    row(o, "max unbalanced-force ratio (pre-peak)", "%.3g", s.max_unbalanced_ratio);
    row(o, "energy balance error", "%.3g", s.energy_error);
    if (s.fabric.enabled) o << format_fabric_trace(s.fabric, s.dimension);
    o << "  stop: " << s.stop_reason << "\n";
    if (c.valid) {
      char line[256];
      o << "  damage stages (axial strain, deviator MPa, cracks):\n";
      for (size_t k = 0; k < c.stages.size(); ++k) {
        const auto& st = c.stages[k];
        std::snprintf(line, sizeof line, "    %zu %-22s %.4g - %.4g   %7.3f - %7.3f   %6.0f\n", k + 1, st.name.c_str(),
                      st.strain_from, st.strain_to, st.stress_from / 1e6, st.stress_to / 1e6, st.cracks);
        o << line;
      }
    }
  }
  if (s.mode == "brazilian") {
    // The peak of 2F / (pi D t) (lab/brazilian.hpp), tracked sample by sample.
    row(o, "Brazilian tensile strength [MPa]", "%.4g", s.peak_stress / 1e6);
    row(o, "diametral strain at peak", "%.4g", s.curve.valid ? s.curve.strain_at_peak : 0.0);
    row(o, "tension cracks", "%.0f", static_cast<double>(s.tension_cracks));
    row(o, "shear cracks", "%.0f", static_cast<double>(s.shear_cracks));
    row(o, "axial strain at first crack", "%.4g", s.first_crack_strain);
    row(o, "final axial strain", "%.4g", s.final_axial_strain);
    o << "  stop: " << s.stop_reason << "\n";
  }
  if (s.restarted_from_step >= 0) row(o, "restarted from step", "%.0f", static_cast<double>(s.restarted_from_step));
  if (s.ranks.count > 1) {
    row(o, "MPI ranks", "%.0f", static_cast<double>(s.ranks.count));
    char line[160];
    std::snprintf(line, sizeof line, "  %-32s %.0f / %.1f\n", "  ghosts a rank, most / mean", s.ranks.most_ghosts,
                  s.ranks.mean_ghosts);
    o << line;
    row(o, "  load imbalance (listed pairs)", "%.3f", s.ranks.mean_pairs > 0 ? s.ranks.most_pairs / s.ranks.mean_pairs : 1.0);
  }
  if (s.checkpoint_bytes > 0) {
    o << "  checkpoint: " << s.checkpoint_file << "\n";
    row(o, "  last checkpoint [MB]", "%.3g", s.checkpoint_bytes / 1e6);
    row(o, "  its write time [s]", "%.3g", s.checkpoint_seconds);
  }
  o << format_membrane_summary(s.membrane_dic);
  row(o, "wall-clock time [s]", "%.1f", s.wall_seconds);
  o << "  output: " << s.output_file << "\n";
  return o.str();
}

std::string format_series(const std::vector<RunSummary>& runs) {
  std::ostringstream o;
  std::vector<double> s3, s1;
  o << "confinement series: sigma3 [MPa]  peak sigma1 [MPa]  peak deviator [MPa]\n";
  char line[256];
  for (const auto& r : runs) {
    std::snprintf(line, sizeof line, "  %14.4g  %17.4g  %19.4g\n", r.confining_stress / 1e6, r.peak_stress / 1e6,
                  r.curve.peak / 1e6);
    o << line;
    s3.push_back(r.confining_stress);
    s1.push_back(r.peak_stress);
  }
  const auto fit = fit_mohr_coulomb(s3, s1);
  if (fit.valid) {
    std::snprintf(line, sizeof line,
                  "Mohr-Coulomb fit: cohesion %.4g MPa, friction angle %.2f deg (sigma1 = %.3f sigma3 + %.4g MPa, "
                  "R^2 %.4f)\n",
                  fit.cohesion / 1e6, fit.friction_angle, fit.slope, fit.intercept / 1e6, fit.r_squared);
    o << line;
  } else {
    o << "Mohr-Coulomb fit: not available (needs two or more confinements with strength growing)\n";
  }
  return o.str();
}

}  // namespace fjdem
