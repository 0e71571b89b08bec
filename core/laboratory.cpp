#include "laboratory.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "errors.hpp"
#include "packing.hpp"
#include "specimen.hpp"

namespace fjdem {

const std::vector<std::string>& time_series_columns() {
  static const std::vector<std::string> columns = {
      "step", "time", "axial_strain", "lateral_strain", "volumetric_strain", "axial_stress", "lateral_stress",
      "deviator_stress", "kinetic_energy", "elastic_energy", "slip_dissipation", "damping_dissipation",
      "wall_work", "energy_error", "unbalanced_ratio", "coordination"};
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

SimulationConfig loading_config(const Scene& scene) {
  SimulationConfig config;
  config.law.modulus = scene.material.effective_modulus;
  config.law.stiffness_ratio = scene.material.stiffness_ratio;
  config.law.friction = scene.material.friction;
  config.law.radius_multiplier = scene.material.radius_multiplier;
  config.law.damping_ratio = scene.damping.viscous;
  config.local_damping = scene.damping.local;
  config.safety = scene.time.safety;
  config.fixed_dt = scene.time.dt;
  config.force_dt = scene.time.force_dt;
  config.gravity = scene.time.gravity;
  return config;
}

template <int Dim>
RunSummary run_dimension(const Scene& scene, const RunOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  Progress progress(!options.quiet, scene.output.progress_interval);
  RunSummary summary;
  summary.dimension = Dim;
  summary.mode = options.pack_only ? "pack" : scene.loading.mode;
  summary.confining_stress = scene.loading.confining_stress;
  summary.output_file = options.output.empty() ? scene.output.file : options.output;

  const SpecimenData specimen =
      scene.specimen.load_from.empty() ? pack_specimen<Dim>(scene, progress) : read_specimen(scene.specimen.load_from);
  summary.particles = specimen.count();
  summary.porosity = specimen.porosity;
  summary.coordination = specimen.coordination;
  summary.locked_in_stress = specimen.locked_in_stress;
  summary.mean_overlap_ratio = specimen.mean_overlap_ratio;
  summary.floaters_removed = specimen.floaters_removed;

  OutputFile out(summary.output_file, scene, run_info());
  out.write_specimen(specimen);
  const bool loading = !options.pack_only && scene.loading.mode != "none";
  out.define_table("time_series", time_series_columns());
  out.define_frames(specimen.count(), {{"x", Dim}, {"v", Dim}, {"omega", kSpinDim<Dim>}, {"radius", 1}, {"force", Dim}});
  out.start();

  Particles<Dim> p = particles_from_specimen<Dim>(specimen, scene.material.density);
  const auto& sp = scene.specimen;
  WallSet<Dim> walls = container_walls<Dim>(sp.shape, specimen.width, specimen.depth, specimen.height,
                                            scene.walls.platen_friction, scene.walls.lateral_friction);
  SimulationConfig config = loading_config(scene);
  const double extent[3] = {specimen.width, Dim == 3 ? specimen.depth : specimen.height, specimen.height};
  for (int k = 0; k < Dim; ++k) {
    config.bounds_lo[k] = -0.5 * extent[k];
    config.bounds_hi[k] = 1.5 * extent[k];
  }
  Simulation<Dim> sim(p, walls, config);

  auto write_frame = [&]() {
    auto host = [](auto view) {
      auto h = Kokkos::create_mirror_view(view);
      Kokkos::deep_copy(h, view);
      return std::vector<double>(h.data(), h.data() + h.size());
    };
    out.append_frame(sim.step_count(), sim.time(),
                     {host(p.x), host(p.v), host(p.omega), host(p.radius), host(p.force)});
  };
  write_frame();

  const auto& ld = scene.loading;
  const double sigma3 = ld.mode == "triaxial" ? ld.confining_stress : 0.0;
  const double max_speed = 10.0 * ld.platen_speed;
  auto hold_lateral = [&](bool platens_too) {
    servo_walls(sim.walls(), sim.wall_loads(), sigma3, ld.servo_gain, sim.dt(), max_speed, platens_too);
  };

  double axial_reference = 0, lateral_reference = 0, volume_reference = 0;
  double peak = 0, strain_at_peak = 0;
  std::vector<std::pair<double, double>> curve;  // (axial strain, deviator) of the loading stage
  long rows = 0;
  auto sample = [&](const SpecimenMeasure& m) {
    const auto e = sim.energy();
    const double axial_strain = (axial_reference - m.height) / axial_reference;
    const double work_scale = std::max({std::fabs(e.wall_work), e.stored(), 1e-300});
    out.append_row("time_series",
                   {static_cast<double>(sim.step_count()), sim.time(), axial_strain,
                    (lateral_reference - m.lateral_size) / lateral_reference,
                    (volume_reference - m.volume) / volume_reference, m.axial_stress, m.lateral_stress,
                    m.axial_stress - m.lateral_stress, e.kinetic, e.elastic, e.slip_and_viscous, e.damping,
                    e.wall_work, e.error() / work_scale, sim.unbalanced_force_ratio(), sim.coordination()});
    if (++rows % 50 == 0) out.flush();
    return axial_strain;
  };

  if (loading) {
    auto m = measure_specimen<Dim>(sim.walls(), sim.wall_loads());
    axial_reference = m.height;
    lateral_reference = m.lateral_size;
    volume_reference = m.volume;
    // Isotropic confinement: every wall servo-controlled to sigma3.
    if (sigma3 > 0.0) {
      progress.begin("confining", ld.max_confinement_steps);
      for (long s = 1; s <= ld.max_confinement_steps; ++s) {
        hold_lateral(true);
        sim.step();
        progress.update(s, sim.time());
        m = measure_specimen<Dim>(sim.walls(), sim.wall_loads());
        if (s % scene.output.sample_interval == 0) sample(m);
        const double tol = ld.confinement_tolerance * sigma3;
        if (std::fabs(m.axial_stress - sigma3) < tol && std::fabs(m.lateral_stress - sigma3) < tol &&
            sim.unbalanced_force_ratio() < ld.quasi_static_limit)
          break;
        if (s == ld.max_confinement_steps)
          throw RuntimeError("confinement did not reach loading.confining_stress = " + std::to_string(sigma3) +
                             " Pa within loading.max_confinement_steps = " + std::to_string(ld.max_confinement_steps));
      }
      progress.end();
    }
    m = measure_specimen<Dim>(sim.walls(), sim.wall_loads());
    axial_reference = m.height;
    lateral_reference = m.lateral_size;
    volume_reference = m.volume;

    // Axial loading at constant platen speed while the lateral walls hold sigma3.
    sim.walls().wall[kBottomPlaten].velocity = ld.platen_speed * sim.walls().wall[kBottomPlaten].normal;
    sim.walls().wall[kTopPlaten].velocity = ld.platen_speed * sim.walls().wall[kTopPlaten].normal;
    const long max_steps =
        static_cast<long>(std::ceil(ld.max_axial_strain * axial_reference / (2.0 * ld.platen_speed * sim.dt())));
    progress.begin("loading", max_steps);
    summary.stop_reason = "maximum axial strain reached (loading.max_axial_strain)";
    for (long s = 1;; ++s) {
      hold_lateral(false);
      sim.step();
      progress.update(s, sim.time());
      if (s % scene.output.sample_interval != 0) continue;
      m = measure_specimen<Dim>(sim.walls(), sim.wall_loads());
      const double strain = sample(m);
      const double deviator = m.axial_stress - m.lateral_stress;
      const double ratio = sim.unbalanced_force_ratio();
      summary.max_unbalanced_ratio = std::max(summary.max_unbalanced_ratio, ratio);
      if (ratio > ld.quasi_static_limit) ++summary.quasi_static_warnings;
      if (deviator > peak) {
        peak = deviator;
        strain_at_peak = strain;
      }
      summary.final_axial_strain = strain;
      curve.emplace_back(strain, deviator);
      if (peak > 0.0 && deviator < ld.stop_fraction * peak && strain > 1.2 * strain_at_peak) {
        summary.stop_reason = "post-peak stress below loading.stop_fraction of the peak";
        break;
      }
      if (strain >= ld.max_axial_strain) break;
    }
    progress.end();
    summary.peak_stress = peak + sigma3;
    summary.strain_at_peak = strain_at_peak;
    // Secant modulus at half the peak deviator (first crossing).
    for (const auto& [strain, deviator] : curve)
      if (deviator >= 0.5 * peak && strain > 0.0) {
        summary.secant_modulus = deviator / strain;
        break;
      }
  }
  write_frame();
  out.close();

  const auto e = sim.energy();
  summary.energy_error = std::fabs(e.error()) / std::max({std::fabs(e.wall_work), e.stored(), 1e-300});
  summary.dt = sim.dt();
  summary.critical_dt = sim.critical_dt();
  summary.steps = sim.step_count();
  summary.simulated_time = sim.time();
  summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  if (summary.quasi_static_warnings > 0 && !options.quiet)
    std::fprintf(stderr, "warning: the unbalanced-force ratio exceeded loading.quasi_static_limit = %g in %d samples "
                 "(max %.3g): lower loading.platen_speed for a quasi-static test\n",
                 ld.quasi_static_limit, summary.quasi_static_warnings, summary.max_unbalanced_ratio);
  return summary;
}

}  // namespace

RunSummary run_scene(const Scene& scene, const RunOptions& options) {
  return scene.dimension == 2 ? run_dimension<2>(scene, options) : run_dimension<3>(scene, options);
}

std::string format_summary(const RunSummary& s) {
  std::ostringstream o;
  char line[256];
  auto row = [&](const char* name, const char* fmt, auto value) {
    std::snprintf(line, sizeof line, "  %-28s ", name);
    o << line;
    std::snprintf(line, sizeof line, fmt, value);
    o << line << "\n";
  };
  o << "fjdem summary (" << s.dimension << "D, " << s.mode << ")\n";
  row("particles", "%zu", s.particles);
  row("porosity", "%.4f", s.porosity);
  row("coordination number", "%.3f", s.coordination);
  row("locked-in stress [Pa]", "%.4g", s.locked_in_stress);
  row("mean overlap / mean radius", "%.3g", s.mean_overlap_ratio);
  if (s.floaters_removed > 0) row("floaters removed", "%d", s.floaters_removed);
  row("time step [s]", "%.4g", s.dt);
  row("critical time step [s]", "%.4g", s.critical_dt);
  row("steps (after packing)", "%ld", s.steps);
  row("simulated time [s]", "%.4g", s.simulated_time);
  if (s.mode == "uniaxial" || s.mode == "triaxial") {
    row("confining stress [Pa]", "%.4g", s.confining_stress);
    row("peak axial stress [Pa]", "%.4g", s.peak_stress);
    row("axial strain at peak", "%.4g", s.strain_at_peak);
    row("secant modulus E50 [Pa]", "%.4g", s.secant_modulus);
    row("final axial strain", "%.4g", s.final_axial_strain);
    row("max unbalanced-force ratio", "%.3g", s.max_unbalanced_ratio);
    row("energy balance error", "%.3g", s.energy_error);
    o << "  stop: " << s.stop_reason << "\n";
  }
  row("wall-clock time [s]", "%.1f", s.wall_seconds);
  o << "  output: " << s.output_file << "\n";
  return o.str();
}

}  // namespace fjdem
