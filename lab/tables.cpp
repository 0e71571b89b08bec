#include "lab/tables.hpp"

#include "analysis/ae_catalogue.hpp"
#include "analysis/bvalue.hpp"
#include "analysis/fabric.hpp"
#include "core/particles.hpp"
#include "lab/laboratory_surface.hpp"

namespace fjdem {

const std::vector<std::string>& time_series_columns() {
  static const std::vector<std::string> columns = {
      "step", "time", "axial_strain", "lateral_strain", "volumetric_strain", "axial_stress", "lateral_stress",
      "deviator_stress", "bonds_intact", "tension_cracks", "shear_cracks", "kinetic_energy", "elastic_energy",
      "slip_dissipation", "damping_dissipation", "bond_breakage_energy", "wall_work", "energy_error",
      "unbalanced_ratio", "coordination", "platen_speed"};
  return columns;
}

const std::vector<std::string>& crack_columns() {
  static const std::vector<std::string> columns = {"step", "time", "type", "x", "y", "z", "first", "second", "element"};
  return columns;
}

const std::vector<std::string>& frame_row_columns() {
  static const std::vector<std::string> columns = {"step", "cracks", "ae_events"};
  return columns;
}

const std::vector<std::string>& damage_stage_columns() {
  static const std::vector<std::string> columns = {"stage",     "strain_from", "strain_to", "stress_from", "stress_to",
                                                   "cracks",    "step_from",   "step_to",   "time_from",   "time_to"};
  return columns;
}

const std::vector<std::string>& curve_analysis_columns() {
  static const std::vector<std::string> columns = {
      "start_step", "start_time", "confining_stress", "peak_axial_stress", "peak_deviator", "strain_at_peak",
      "modulus", "initial_modulus", "poisson_ratio", "compaction_strain", "crack_initiation_stress",
      "crack_damage_stress", "valid"};
  return columns;
}

template <int Dim>
std::vector<FrameField> frame_fields() {
  return {{"x", Dim}, {"v", Dim}, {"omega", kSpinDim<Dim>}, {"radius", 1}, {"force", Dim}, {"damage", 1}};
}

const std::vector<RowField>& joint_frame_fields() {
  static const std::vector<RowField> fields = {{"pairs", 2, true},
                                               {"state", 1, true},
                                               {"bonded_elements", 1, true},
                                               {"normal_force", 1, false},
                                               {"shear_force", 1, false}};
  return fields;
}

template <int Dim>
void define_laboratory_outputs(OutputFile& out, const Scene& scene, std::size_t particles) {
  out.define_table("time_series", time_series_columns());
  out.define_table("cracks", crack_columns());
  out.define_table("curve_analysis", curve_analysis_columns());
  out.define_table("damage_stages", damage_stage_columns());
  if (scene.flat_joint.enabled) out.define_frame_rows("joint_frames", joint_frame_fields());
  if (scene.acoustic_emission.enabled) {
    out.define_table("ae_events", ae_event_columns());
    // The catalogue's statistics, written once at the end of the run (analysis/bvalue.hpp).
    out.define_table("ae_magnitudes", magnitude_columns());
    out.define_table("ae_b_values", b_value_columns());
    out.define_table("ae_b_windows", b_window_columns());
  }
  if (scene.fabric.enabled) {
    out.define_table("fabric", fabric_columns(Dim));
    out.define_table("fabric_rose", fabric_rose_columns(Dim));
  }
  define_surface_outputs(out, scene);
  out.define_table("frame_rows", frame_row_columns());
  out.define_frames(particles, frame_fields<Dim>());
}

template std::vector<FrameField> frame_fields<2>();
template std::vector<FrameField> frame_fields<3>();
template void define_laboratory_outputs<2>(OutputFile&, const Scene&, std::size_t);
template void define_laboratory_outputs<3>(OutputFile&, const Scene&, std::size_t);

}  // namespace fjdem
