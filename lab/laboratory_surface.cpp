#include "lab/laboratory_surface.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "io/checkpoint.hpp"

namespace fjdem {

namespace {

// The specimen measured on the membrane: its cross-section and area, the pressure its contacts carry.
template <int Dim>
SpecimenMeasure measure_with_membrane(const WallSet<Dim>& walls, const std::vector<WallLoad<Dim>>& loads,
                                      const WallLoad<Dim>& membrane_load, const MembraneCoupling<Dim>& membrane) {
  constexpr int axis = Dim - 1;
  SpecimenMeasure m;
  m.height = walls.wall[kTopPlaten].point[axis] - walls.wall[kBottomPlaten].point[axis];
  const double section = membrane.cross_section();  // 2D: the width, unit thickness
  m.lateral_size = Dim == 2 ? section : 2.0 * std::sqrt(section / kPi);
  m.volume = section * m.height;
  if (loads.size() >= 2)
    m.axial_stress = 0.5 * (loads[kBottomPlaten].normal_force + loads[kTopPlaten].normal_force) / section;
  const double area = membrane.lateral_area();
  m.lateral_stress = area > 0 ? membrane_load.normal_force / area : 0.0;
  return m;
}

DicConfig dic_config(const DicParams& params, const SpecimenData& specimen) {
  DicConfig c;
  c.scalar = params.scalar;
  c.spacing = params.spacing;
  c.window = params.window;
  c.shape = specimen.shape;
  c.width = specimen.width;
  c.depth = specimen.depth;
  c.height = specimen.height;
  for (double r : specimen.radius) c.mean_radius += r / specimen.radius.size();
  return c;
}

}  // namespace

template <int Dim>
WallSet<Dim> lateral_walls_for(const Scene& scene, WallSet<Dim> walls) {
  if (scene.membrane.enabled) walls.count = kFirstLateralWall;  // the platens only
  return walls;
}

const std::vector<std::string>& membrane_columns() {
  static const std::vector<std::string> columns = {
      "step", "time", "axial_strain", "pressure", "contact_pressure", "cross_section", "lateral_area",
      "coupling_steps", "uploads", "downloads", "rebuilds", "substeps", "mass_scale"};
  return columns;
}

const std::vector<std::string>& dic_columns() {
  static const std::vector<std::string> columns = {"step", "time", "axial_strain", "mean", "deviation",
                                                   "growth_rate", "log_growth_rate", "frame"};
  return columns;
}

const std::vector<std::string>& dic_stage_columns() {
  static const std::vector<std::string> columns = {"stage", "strain_from", "strain_to", "deviation_from",
                                                   "deviation_to", "growth_rate", "log_growth_rate", "evaluation",
                                                   "frame"};
  return columns;
}

void define_surface_outputs(OutputFile& out, const Scene& scene) {
  if (scene.membrane.enabled) out.define_table("membrane", membrane_columns());
  if (!scene.dic.enabled) return;
  out.define_table("dic", dic_columns());
  out.define_table("dic_stages", dic_stage_columns());
  const int dim = scene.dimension;
  out.define_frame_rows("dic_frames", {{"x", dim, false},
                                       {"u", dim, false},
                                       {"u_horizontal", 1, false},
                                       {"strain", 3, false},
                                       {"scalar", 1, false}});
  out.define_frame_rows("dic_cells", {{"corners", 3, true}});
}

template <int Dim>
LaboratorySurface<Dim>::LaboratorySurface(const Scene& scene, const SpecimenData& specimen, Simulation<Dim>& sim,
                                          MembraneRunSummary& summary)
    : scene_(scene), summary_(summary) {
  if (scene.membrane.enabled) {
    const auto& mp = scene.membrane;
    double mean_radius = 0.0;
    for (double r : specimen.radius) mean_radius += r / specimen.radius.size();
    const double edge = mp.edge_length > 0 ? mp.edge_length : 5.0 * mean_radius;
    MembraneMaterial material;
    material.thickness = mp.thickness;
    material.modulus = mp.modulus;
    material.poisson = mp.poisson;
    material.density = mp.density;
    material.damping = mp.damping;
    const auto mesh = lateral_membrane_mesh<Dim>(specimen.shape, specimen.width, specimen.depth, specimen.height, edge);
    MembraneCouplingConfig config;
    config.pressure = scene.loading.mode == "triaxial" ? scene.loading.confining_stress : 0.0;
    config.contact_stiffness = mp.contact_stiffness;
    config.friction = scene.walls.lateral_friction;
    config.interval = mp.coupling_interval;
    auto membrane = std::make_shared<MembraneCoupling<Dim>>(Membrane<Dim>(mesh, material), config);
    membrane_ = membrane.get();
    sim.attach_membrane(std::move(membrane));
    summary_.membrane = true;
    summary_.nodes = mesh.nodes();
    summary_.elements = static_cast<int>(mesh.elements.size());
    summary_.pressure = config.pressure;
  }
  if (scene.dic.enabled) {
    dic_.emplace(dic_config(scene.dic, specimen), membrane_);
    summary_.dic = true;
    summary_.dic_points_on = dic_->on_membrane() ? "membrane nodes" : "particle grid";
    summary_.dic_scalar = scene.dic.scalar;
    summary_.dic_points = static_cast<int>(dic_->surface().reference.size());
  }
  start_ = std::chrono::steady_clock::now();
}

template <int Dim>
SpecimenMeasure LaboratorySurface<Dim>::measure(const Simulation<Dim>& sim, const SpecimenMeasure& from_walls) const {
  if (!membrane_) return from_walls;
  return measure_with_membrane<Dim>(sim.walls(), sim.wall_loads(), sim.membrane_load(), *membrane_);
}

template <int Dim>
void LaboratorySurface<Dim>::servo_platens(Simulation<Dim>& sim, double target, double gain, double max_speed) const {
  const double area = membrane_->cross_section();
  auto& walls = sim.walls();
  for (int w : {kBottomPlaten, kTopPlaten}) {
    const auto& load = sim.wall_loads()[w];
    const double force_error = target * area - load.normal_force;
    double speed = load.stiffness > 0.0 ? gain * force_error / (load.stiffness * sim.dt()) : max_speed;
    speed = std::max(-max_speed, std::min(max_speed, speed));
    walls.wall[w].velocity = speed * walls.wall[w].normal;
  }
}

template <int Dim>
void LaboratorySurface<Dim>::sample(OutputFile& out, const Simulation<Dim>& sim, double axial_strain,
                                    const SpecimenMeasure& m, bool loading) {
  if (!membrane_) return;
  const auto& c = membrane_->counters();
  out.append_row("membrane", {static_cast<double>(sim.step_count()), sim.time(), axial_strain,
                              membrane_->config().pressure, m.lateral_stress, membrane_->cross_section(),
                              membrane_->lateral_area(), static_cast<double>(c.coupling_steps),
                              static_cast<double>(c.uploads), static_cast<double>(c.downloads),
                              static_cast<double>(c.rebuilds), static_cast<double>(c.substeps), c.mass_scale});
  last_pressure_ = m.lateral_stress;
  if (!loading) return;
  if (pressure_samples_ == 0) summary_.loading_pressure_min = summary_.loading_pressure_max = m.lateral_stress;
  summary_.loading_pressure_min = std::min(summary_.loading_pressure_min, m.lateral_stress);
  summary_.loading_pressure_max = std::max(summary_.loading_pressure_max, m.lateral_stress);
  pressure_sum_ += m.lateral_stress;
  summary_.loading_pressure_mean = pressure_sum_ / ++pressure_samples_;
}

template <int Dim>
void LaboratorySurface<Dim>::begin_loading(const Particles<Dim>& p, const Simulation<Dim>& sim, OutputFile& out) {
  summary_.confined_pressure = last_pressure_;
  if (!dic_) return;
  constexpr int axis = Dim - 1;
  height0_ = sim.walls().wall[kTopPlaten].point[axis] - sim.walls().wall[kBottomPlaten].point[axis];
  dic_->set_reference(p);
  RowValues corners;
  for (const auto& t : dic_->surface().triangles)
    for (int a : t) corners.integer.push_back(a);
  out.append_frame_rows("dic_cells", dic_->surface().triangles.size(), {corners});
  evaluate_dic(p, sim, out);
}

template <int Dim>
void LaboratorySurface<Dim>::after_loading_step(long stage_step, const Particles<Dim>& p, const Simulation<Dim>& sim,
                                                OutputFile& out) {
  if (!dic_) return;
  const int every = scene_.dic.interval > 0 ? scene_.dic.interval : scene_.output.sample_interval;
  if (stage_step % every == 0) evaluate_dic(p, sim, out);
}

template <int Dim>
void LaboratorySurface<Dim>::evaluate_dic(const Particles<Dim>& p, const Simulation<Dim>& sim, OutputFile& out) {
  constexpr int axis = Dim - 1;
  const double height = sim.walls().wall[kTopPlaten].point[axis] - sim.walls().wall[kBottomPlaten].point[axis];
  const double axial_strain = (height0_ - height) / height0_;
  const DicField field = dic_->evaluate(p);
  double growth = 0.0, log_growth = 0.0;
  if (!series_.empty()) {
    const DicSample& before = series_.back();
    const double de = axial_strain - before.axial_strain;
    if (de > 0) {
      growth = (field.deviation - before.deviation) / de;
      if (field.deviation > 0 && before.deviation > 0) log_growth = std::log(field.deviation / before.deviation) / de;
    }
  }
  int frame = -1;
  if (static_cast<long>(series_.size()) % scene_.dic.field_interval == 0) {
    const std::size_t n = field.scalar.size();
    RowValues x, u, horizontal, strain, scalar;
    // 2D points live at (x, 0, y) in the DIC's 3D coordinates; the file keeps (x, y).
    const int components[3] = {0, Dim == 3 ? 1 : 2, 2};
    for (std::size_t a = 0; a < n; ++a) {
      for (int k = 0; k < Dim; ++k) {
        x.real.push_back(dic_->current()[a](components[k]));
        u.real.push_back(field.displacement[a](components[k]));
      }
      horizontal.real.push_back(field.horizontal_displacement[a]);
      for (int k = 0; k < 3; ++k) strain.real.push_back(field.nodal_strain[a](k));
      scalar.real.push_back(field.scalar[a]);
    }
    out.append_frame_rows("dic_frames", n, {x, u, horizontal, strain, scalar});
    frame = static_cast<int>(frames_++);
    out.flush();
  }
  frame_of_.push_back(frame);
  series_.push_back({axial_strain, field.deviation});
  out.append_row("dic", {static_cast<double>(sim.step_count()), sim.time(), axial_strain, field.mean, field.deviation,
                         growth, log_growth, static_cast<double>(frame)});
  summary_.dic_evaluations = static_cast<long>(series_.size());
  summary_.dic_frames = frames_;
  summary_.dic_particle_copies = dic_->particle_copies();
}

template <int Dim>
void LaboratorySurface<Dim>::finish(const CurveAnalysis& curve, OutputFile& out) {
  if (membrane_) summary_.counters = membrane_->counters();
  summary_.stage_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (!dic_) return;
  summary_.stages = check_stages_against_dic(curve, series_);
  for (std::size_t s = 0; s < summary_.stages.size(); ++s) {
    const auto& st = summary_.stages[s];
    // The frame nearest the stage's end among the evaluations that wrote one.
    int frame = -1;
    double best = 1e300;
    for (std::size_t k = 0; k < series_.size(); ++k)
      if (frame_of_[k] >= 0 && std::fabs(series_[k].axial_strain - st.strain_to) < best) {
        best = std::fabs(series_[k].axial_strain - st.strain_to);
        frame = frame_of_[k];
      }
    out.append_row("dic_stages", {static_cast<double>(s + 1), st.strain_from, st.strain_to, st.deviation_from,
                                  st.deviation_to, st.growth_rate, st.log_growth_rate,
                                  static_cast<double>(st.sample_to), static_cast<double>(frame)});
  }
}

template <int Dim>
template <class Self, class Visit>
void LaboratorySurface<Dim>::visit_scalars(Self& self, Visit&& visit) {
  visit("height0", self.height0_);
  visit("last_pressure", self.last_pressure_);
  visit("pressure_sum", self.pressure_sum_);
  visit("pressure_samples", self.pressure_samples_);
  visit("frames", self.frames_);
  auto& s = self.summary_;
  visit("confined_pressure", s.confined_pressure);
  visit("loading_pressure_mean", s.loading_pressure_mean);
  visit("loading_pressure_min", s.loading_pressure_min);
  visit("loading_pressure_max", s.loading_pressure_max);
  visit("dic_evaluations", s.dic_evaluations);
  visit("dic_frames", s.dic_frames);
  visit("dic_particle_copies", s.dic_particle_copies);
}

template <int Dim>
void LaboratorySurface<Dim>::save_checkpoint(StateWriter& w) const {
  if (dic_) {
    auto g = w.group("dic");
    dic_->save_checkpoint(w);
  }
  w.records("series", series_);
  w.vector("frame_of", frame_of_);
  visit_scalars(*this, [&w](const char* name, const auto& v) { w.value(name, v); });
  w.value("seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
}

template <int Dim>
void LaboratorySurface<Dim>::load_checkpoint(StateReader& r) {
  if (dic_) {
    auto g = r.group("dic");
    dic_->load_checkpoint(r);
  }
  series_ = r.records<DicSample>("series");
  frame_of_ = r.vector<int>("frame_of");
  if (frame_of_.size() != series_.size()) r.fail("the DIC series and its frame list differ in length");
  visit_scalars(*this, [&r](const char* name, auto& v) { r.value_into(name, v); });
  // The stage's wall-clock time goes on from the checkpoint's.
  start_ = std::chrono::steady_clock::now() -
           std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(r.real("seconds")));
}

std::string format_membrane_summary(const MembraneRunSummary& s) {
  std::ostringstream o;
  char line[256];
  auto row = [&](const char* name, const char* fmt, double value) {
    std::snprintf(line, sizeof line, "  %-32s ", name);
    o << line;
    std::snprintf(line, sizeof line, fmt, value);
    o << line << "\n";
  };
  if (s.membrane) {
    const auto& c = s.counters;
    const double couplings = std::max<long>(1, c.coupling_steps);
    o << "  membrane (docs/membrane.md):\n";
    std::snprintf(line, sizeof line, "    %-30s %d / %d\n", "nodes / elements", s.nodes, s.elements);
    o << line;
    row("  applied pressure [MPa]", "%.4g", s.pressure / 1e6);
    row("  contact pressure, confined [MPa]", "%.4g", s.confined_pressure / 1e6);
    row("  contact pressure, loading mean [MPa]", "%.4g", s.loading_pressure_mean / 1e6);
    std::snprintf(line, sizeof line, "    %-30s %.4g - %.4g\n", "loading min - max [MPa]", s.loading_pressure_min / 1e6,
                  s.loading_pressure_max / 1e6);
    o << line;
    row("  coupling steps", "%.0f", static_cast<double>(c.coupling_steps));
    row("  host->device copies / coupling", "%.3f", c.uploads / couplings);
    row("  device->host copies / coupling", "%.3f", c.downloads / couplings);
    std::snprintf(line, sizeof line, "    %-30s %ld (%ld)\n", "candidate rebuilds (copies)", c.rebuilds,
                  c.rebuild_copies);
    o << line;
    row("  FEM sub-steps / coupling", "%.3g", c.substeps / couplings);
    row("  node mass scale", "%.3g", c.mass_scale);
    row("  coupling share of wall-clock", "%.3f", s.stage_seconds > 0 ? c.seconds() / s.stage_seconds : 0.0);
  }
  if (s.dic) {
    std::snprintf(line, sizeof line, "  virtual DIC: %d points on the %s, scalar %s, %ld evaluations, %ld frames\n",
                  s.dic_points, s.dic_points_on.c_str(), s.dic_scalar.c_str(), s.dic_evaluations, s.dic_frames);
    o << line;
    if (!s.stages.empty()) {
      o << "  damage stages against S (axial strain, S from - to, dS/de, dlnS/de):\n";
      for (std::size_t k = 0; k < s.stages.size(); ++k) {
        const auto& st = s.stages[k];
        std::snprintf(line, sizeof line, "    %zu %-22s %.4g - %.4g   %.4g - %.4g   %9.4g   %9.4g\n", k + 1,
                      st.name.c_str(), st.strain_from, st.strain_to, st.deviation_from, st.deviation_to,
                      st.growth_rate, st.log_growth_rate);
        o << line;
      }
    }
  }
  return o.str();
}

template WallSet<2> lateral_walls_for<2>(const Scene&, WallSet<2>);
template WallSet<3> lateral_walls_for<3>(const Scene&, WallSet<3>);
template class LaboratorySurface<2>;
template class LaboratorySurface<3>;

}  // namespace fjdem
