#include "laboratory.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "errors.hpp"
#include "packing.hpp"
#include "specimen.hpp"

namespace fjdem {

const std::vector<std::string>& time_series_columns() {
  static const std::vector<std::string> columns = {
      "step", "time", "axial_strain", "lateral_strain", "volumetric_strain", "axial_stress", "lateral_stress",
      "deviator_stress", "bonds_intact", "tension_cracks", "shear_cracks", "kinetic_energy", "elastic_energy",
      "slip_dissipation", "damping_dissipation", "bond_breakage_energy", "wall_work", "energy_error",
      "unbalanced_ratio", "coordination"};
  return columns;
}

const std::vector<std::string>& crack_columns() {
  static const std::vector<std::string> columns = {"step", "time", "type", "x", "y", "z", "first", "second", "element"};
  return columns;
}

namespace {

RunInfo run_info() {
  RunInfo info;
  info.version = FJDEM_VERSION;
  info.backend = Kokkos::DefaultExecutionSpace::name();
  info.threads = Kokkos::DefaultExecutionSpace().concurrency();
  return info;
}

SimulationConfig loading_config(const Scene& scene, double smallest_radius) {
  SimulationConfig config;
  const auto& mat = scene.material;
  config.law.modulus = mat.effective_modulus;
  config.law.stiffness_ratio = mat.stiffness_ratio;
  config.law.friction = mat.friction;
  config.law.radius_multiplier = mat.radius_multiplier;
  config.law.damping_ratio = scene.damping.viscous;
  config.local_damping = scene.damping.local;
  config.safety = scene.time.safety;
  config.fixed_dt = scene.time.dt;
  config.force_dt = scene.time.force_dt;
  config.gravity = scene.time.gravity;
  const auto& fj = scene.flat_joint;
  if (fj.enabled) {
    config.flat_joints = true;
    FlatJointLaw& law = config.joint_law;
    law.modulus = mat.effective_modulus;
    law.stiffness_ratio = mat.stiffness_ratio;
    law.friction = mat.friction;
    law.radius_multiplier = mat.radius_multiplier;
    law.tensile_strength = fj.tensile_strength;
    law.cohesion = fj.cohesion;
    law.tan_friction_angle = std::tan(fj.friction_angle * kPi / 180.0);
    law.elements = fj.elements;
    law.rings = fj.rings;
    law.sectors = fj.sectors;
    law.twist = fj.twist;
    config.range = fj.installation_gap * smallest_radius;  // joints act up to the installation gap
    law.separation_gap = config.range;
  }
  return config;
}

template <int Dim>
class LaboratoryTest {
 public:
  // Builds the simulation (the time step is checked here) and installs the joints; nothing is
  // written yet, so a refused scene leaves no output file.
  LaboratoryTest(const Scene& scene, const SpecimenData& specimen, Progress& progress, RunSummary& summary)
      : scene_(scene), progress_(progress), summary_(summary),
        particles_(particles_from_specimen<Dim>(specimen, scene.material.density)),
        sim_(particles_,
             container_walls<Dim>(scene.specimen.shape, specimen.width, specimen.depth, specimen.height,
                                  scene.walls.platen_friction, scene.walls.lateral_friction),
             config_for(scene, specimen)) {
    if (scene.flat_joint.enabled) {
      const auto& fj = scene.flat_joint;
      JointInstallation how;
      how.installation_gap = sim_.config().range;
      how.bonded_fraction = fj.bonded_fraction;
      how.initial_gap = fj.gap;
      how.slit = fj.unbonded == "slit";
      how.seed = scene.seed;
      const JointCounts counts = sim_.install_flat_joints(how);
      summary_.joints = counts.joints;
      summary_.bonded_joints = counts.bonded_joints;
      summary_.bonds_installed = summary_.bonds_intact = counts.bonded_elements;
    }
  }

  void run(bool loading, OutputFile& out) {
    out_ = &out;
    write_frame();
    if (loading) {
      reference();
      if (sigma3() > 0.0) confine();
      reference();
      load();
    }
    drain_cracks();
    write_frame();
  }

 private:
  static SimulationConfig config_for(const Scene& scene, const SpecimenData& specimen) {
    const double smallest = *std::min_element(specimen.radius.begin(), specimen.radius.end());
    SimulationConfig config = loading_config(scene, smallest);
    const double extent[3] = {specimen.width, Dim == 3 ? specimen.depth : specimen.height, specimen.height};
    for (int k = 0; k < Dim; ++k) {
      config.bounds_lo[k] = -0.5 * extent[k];
      config.bounds_hi[k] = 1.5 * extent[k];
    }
    return config;
  }

  double sigma3() const { return scene_.loading.mode == "triaxial" ? scene_.loading.confining_stress : 0.0; }
  double max_wall_speed() const { return 10.0 * scene_.loading.platen_speed; }
  SpecimenMeasure measure() const { return measure_specimen<Dim>(sim_.walls(), sim_.wall_loads()); }

  // Progress line and particle frames (output.frame_interval; 0: first and last only).
  void after_step(long stage_step) {
    progress_.update(stage_step, sim_.time());
    const int every = scene_.output.frame_interval;
    if (every > 0 && sim_.step_count() % every == 0) write_frame();
  }

  void reference() {
    height0_ = measure().height;
    x_reference_ = typename Particles<Dim>::Vectors("x_reference", particles_.count);
    Kokkos::deep_copy(x_reference_, particles_.x);
  }

  void write_frame() {
    auto host = [](auto view) {
      auto h = Kokkos::create_mirror_view(view);
      Kokkos::deep_copy(h, view);
      return std::vector<double>(h.data(), h.data() + h.size());
    };
    const auto& p = particles_;
    out_->append_frame(sim_.step_count(), sim_.time(), {host(p.x), host(p.v), host(p.omega), host(p.radius), host(p.force)});
  }

  void drain_cracks() {
    for (const Crack& c : sim_.drain_cracks()) {
      (c.type == kTensionCrack ? summary_.tension_cracks : summary_.shear_cracks)++;
      out_->append_row("cracks", {static_cast<double>(c.step), c.time, static_cast<double>(c.type), c.position[0],
                                 c.position[1], c.position[2], static_cast<double>(c.first),
                                 static_cast<double>(c.second), static_cast<double>(c.element)});
    }
  }

  // One row of the time series; returns the measures.
  SpecimenMeasure sample() {
    drain_cracks();
    const auto m = measure();
    const auto e = sim_.energy();
    axial_strain_ = (height0_ - m.height) / height0_;
    lateral_strain_ = particle_lateral_strain<Dim>(particles_, x_reference_);
    volumetric_strain_ = axial_strain_ + (Dim - 1) * lateral_strain_;  // small strains
    if (scene_.flat_joint.enabled) summary_.bonds_intact = sim_.joint_counts().bonded_elements;
    const double work_scale = std::max({std::fabs(e.wall_work), e.stored(), 1e-300});
    out_->append_row("time_series",
                    {static_cast<double>(sim_.step_count()), sim_.time(), axial_strain_, lateral_strain_,
                     volumetric_strain_, m.axial_stress, m.lateral_stress, m.axial_stress - m.lateral_stress,
                     static_cast<double>(summary_.bonds_intact), static_cast<double>(summary_.tension_cracks),
                     static_cast<double>(summary_.shear_cracks), e.kinetic, e.elastic, e.slip_and_viscous, e.damping,
                     e.bond_breakage, e.wall_work, e.error() / work_scale, sim_.unbalanced_force_ratio(),
                     sim_.coordination()});
    if (++rows_ % 50 == 0) out_->flush();
    return m;
  }

  // Isotropic confinement: every wall servo-controlled to sigma3.
  void confine() {
    const auto& ld = scene_.loading;
    const double target = sigma3();
    progress_.begin("confining", ld.max_confinement_steps);
    for (long s = 1; s <= ld.max_confinement_steps; ++s) {
      servo_walls(sim_.walls(), sim_.wall_loads(), target, ld.servo_gain, sim_.dt(), max_wall_speed(), true);
      sim_.step();
      after_step(s);
      if (s % scene_.output.sample_interval != 0) continue;
      const auto m = sample();
      const double tol = ld.confinement_tolerance * target;
      if (std::fabs(m.axial_stress - target) < tol && std::fabs(m.lateral_stress - target) < tol &&
          sim_.unbalanced_force_ratio() < ld.quasi_static_limit) {
        progress_.end();
        return;
      }
    }
    progress_.end();
    throw RuntimeError("confinement did not reach loading.confining_stress = " + std::to_string(target) +
                       " Pa within loading.max_confinement_steps = " + std::to_string(ld.max_confinement_steps));
  }

  // Platens at constant speed while the lateral walls hold sigma3, until the stop rule.
  void load() {
    const auto& ld = scene_.loading;
    auto& walls = sim_.walls();
    for (int w : {kBottomPlaten, kTopPlaten}) walls.wall[w].velocity = ld.platen_speed * walls.wall[w].normal;
    const long max_steps =
        static_cast<long>(std::ceil(ld.max_axial_strain * height0_ / (2.0 * ld.platen_speed * sim_.dt())));
    const long cracks_before = summary_.tension_cracks + summary_.shear_cracks;
    std::vector<CurvePoint> curve;
    double peak = 0, strain_at_peak = 0, sigma1_at_peak = 0;
    summary_.stop_reason = "maximum axial strain reached (loading.max_axial_strain)";
    progress_.begin("loading", max_steps);
    for (long s = 1;; ++s) {
      servo_walls(sim_.walls(), sim_.wall_loads(), sigma3(), ld.servo_gain, sim_.dt(), max_wall_speed(), false);
      sim_.step();
      after_step(s);
      if (s % scene_.output.sample_interval != 0) continue;
      const auto m = sample();
      const double deviator = m.axial_stress - m.lateral_stress;
      const double cracks = summary_.tension_cracks + summary_.shear_cracks - cracks_before;
      if (cracks > 0 && summary_.first_crack_strain < 0) summary_.first_crack_strain = axial_strain_;
      curve.push_back({axial_strain_, lateral_strain_, volumetric_strain_, deviator, cracks});
      // The quasi-static measure counts before the peak; failure itself is dynamic.
      const double ratio = sim_.unbalanced_force_ratio();
      if (deviator >= peak) {
        summary_.max_unbalanced_ratio = std::max(summary_.max_unbalanced_ratio, ratio);
        if (ratio > ld.quasi_static_limit) ++summary_.quasi_static_warnings;
      }
      if (deviator > peak) {
        peak = deviator;
        strain_at_peak = axial_strain_;
        sigma1_at_peak = m.axial_stress;
      }
      summary_.final_axial_strain = axial_strain_;
      if (peak > 0.0 && deviator < ld.stop_fraction * peak && axial_strain_ > 1.05 * strain_at_peak) {
        summary_.stop_reason = "post-peak stress below loading.stop_fraction of the peak";
        break;
      }
      if (axial_strain_ >= ld.max_axial_strain) break;
    }
    progress_.end();
    summary_.peak_stress = sigma1_at_peak;
    summary_.curve = analyse_curve(curve);
  }

 public:
  const Simulation<Dim>& simulation() const { return sim_; }

 private:
  const Scene& scene_;
  OutputFile* out_ = nullptr;
  Progress& progress_;
  RunSummary& summary_;
  Particles<Dim> particles_;
  Simulation<Dim> sim_;
  double height0_ = 0;
  typename Particles<Dim>::Vectors x_reference_;  // positions at the start of the stage
  double axial_strain_ = 0, lateral_strain_ = 0, volumetric_strain_ = 0;
  long rows_ = 0;
};

template <int Dim>
RunSummary run_dimension(const Scene& scene, const RunOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  Progress progress(!options.quiet, scene.output.progress_interval);
  RunSummary summary;
  summary.dimension = Dim;
  summary.mode = options.pack_only ? "pack" : scene.loading.mode;
  summary.confining_stress = scene.loading.mode == "triaxial" ? scene.loading.confining_stress : 0.0;
  summary.output_file = options.output.empty() ? scene.output.file : options.output;
  summary.porosity_target = scene.specimen.porosity;

  const SpecimenData specimen =
      scene.specimen.load_from.empty() ? pack_specimen<Dim>(scene, progress) : read_specimen(scene.specimen.load_from);
  summary.particles = specimen.count();
  summary.porosity = specimen.porosity;
  summary.coordination = specimen.coordination;
  summary.locked_in_stress = specimen.locked_in_stress;
  summary.mean_overlap_ratio = specimen.mean_overlap_ratio;
  summary.floaters_removed = specimen.floaters_removed;

  LaboratoryTest<Dim> test(scene, specimen, progress, summary);
  OutputFile out(summary.output_file, scene, run_info());
  out.write_specimen(specimen);
  out.define_table("time_series", time_series_columns());
  out.define_table("cracks", crack_columns());
  out.define_frames(specimen.count(), {{"x", Dim}, {"v", Dim}, {"omega", kSpinDim<Dim>}, {"radius", 1}, {"force", Dim}});
  out.start();

  test.run(!options.pack_only && scene.loading.mode != "none", out);
  out.close();

  const auto& sim = test.simulation();
  const auto e = sim.energy();
  summary.energy_error = std::fabs(e.error()) / std::max({std::fabs(e.wall_work), e.stored(), 1e-300});
  summary.dt = sim.dt();
  summary.critical_dt = sim.critical_dt();
  summary.steps = sim.step_count();
  summary.simulated_time = sim.time();
  summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  if (summary.quasi_static_warnings > 0 && !options.quiet)
    std::fprintf(stderr,
                 "warning: the unbalanced-force ratio exceeded loading.quasi_static_limit = %g in %d samples "
                 "(max %.3g): lower loading.platen_speed for a quasi-static test\n",
                 scene.loading.quasi_static_limit, summary.quasi_static_warnings, summary.max_unbalanced_ratio);
  if (std::fabs(summary.porosity - summary.porosity_target) > 0.01 && !options.quiet)
    std::fprintf(stderr,
                 "warning: the packing jammed at porosity %.4f, not specimen.porosity = %.4f: a frictionless "
                 "packing cannot be denser than its jamming point at specimen.locked_in_stress\n",
                 summary.porosity, summary.porosity_target);
  return summary;
}

}  // namespace

RunSummary run_scene(const Scene& scene, const RunOptions& options) {
  return scene.dimension == 2 ? run_dimension<2>(scene, options) : run_dimension<3>(scene, options);
}

std::vector<RunSummary> run_series(const Scene& scene, const std::string& key, const std::vector<std::string>& values,
                                   const RunOptions& options) {
  namespace fs = std::filesystem;
  const fs::path base = options.output.empty() ? fs::path(scene.output.file) : fs::path(options.output);
  const std::string stem = (base.parent_path() / base.stem()).string();
  Scene first = scene;
  if (first.specimen.load_from.empty()) {
    // Pack once; every run of the series loads the same specimen.
    RunOptions pack = options;
    pack.pack_only = true;
    pack.output = stem + "_specimen.h5";
    run_scene(first, pack);
    first.specimen.load_from = pack.output;
  }
  std::vector<RunSummary> runs;
  for (size_t k = 0; k < values.size(); ++k) {
    std::vector<std::string> overrides = scene.overrides;
    overrides.push_back("specimen.load_from=\"" + first.specimen.load_from + "\"");
    overrides.push_back(key + "=" + values[k]);
    const Scene one = parse_scene(scene.source_text, scene.source_name, overrides);
    RunOptions run = options;
    run.output = stem + "_" + std::to_string(k + 1) + ".h5";
    runs.push_back(run_scene(one, run));
  }
  return runs;
}

namespace {

void row(std::ostringstream& o, const char* name, const char* fmt, double value) {
  char line[256];
  std::snprintf(line, sizeof line, "  %-32s ", name);
  o << line;
  std::snprintf(line, sizeof line, fmt, value);
  o << line << "\n";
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
    row(o, "axial strain at first crack", "%.4g", s.first_crack_strain);
    row(o, "final axial strain", "%.4g", s.final_axial_strain);
    row(o, "max unbalanced-force ratio (pre-peak)", "%.3g", s.max_unbalanced_ratio);
    row(o, "energy balance error", "%.3g", s.energy_error);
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
