#include "lab/laboratory.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <sstream>

#include "analysis/ae_catalogue.hpp"
#include "lab/brazilian.hpp"
#include "analysis/bvalue.hpp"
#include "io/checkpoint.hpp"
#include "lab/laboratory_surface.hpp"
#include "coupling/membrane_coupling.hpp"
#include "core/errors.hpp"
#include "kernels/damage.hpp"
#include "kernels/fabric.hpp"
#include "lab/packing.hpp"
#include "core/profiling.hpp"
#include "lab/specimen.hpp"
#include "io/xdmf.hpp"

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

// The rows /cracks and /ae_events held when each particle frame was written: the XDMF file shows
// those with the frame, and a restart reads them back (events are recorded when they finish,
// which their columns do not tell).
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

namespace {

// The particle fields of /frames and the joint fields of /joint_frames (docs/output.md).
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
  config.fault_check_interval = scene.faults.check_interval;
  config.kinetic_energy_factor = scene.faults.kinetic_energy_factor;
  config.energy_error_limit = scene.faults.energy_error_limit;
  const auto& ae = scene.acoustic_emission;
  if (ae.enabled) {
    config.acoustic_emission = true;
    config.ae.merge_radius_factor = ae.merge_radius_factor;
    config.ae.duration_steps = ae.duration_steps;
    config.ae.event_capacity = ae.event_capacity;
    if (ae.duration == "s_wave")
      config.ae.s_wave_speed = s_wave_speed(scene.dimension, mat.effective_modulus, mat.stiffness_ratio, mat.density,
                                            scene.specimen.porosity);
  }
  return config;
}

// Keys that may differ between a run and its restart: they change no result.
bool free_at_restart(const std::string& key) {
  return key.rfind("checkpoint.", 0) == 0 || key.rfind("faults.", 0) == 0 || key == "output.file" ||
         key == "output.progress_interval";
}

const char* signal_name(int signal_number) {
  return signal_number == SIGINT ? "SIGINT" : signal_number == SIGTERM ? "SIGTERM" : "a signal";
}

// When the laboratory stages write checkpoints (scene [checkpoint]), and where.
struct CheckpointSchedule {
  using Clock = std::chrono::steady_clock;
  std::string path;                  // the checkpoint file
  std::string scene_path;            // for the restart command in messages
  int interval_steps = 0;
  double interval_seconds = 0;
  long last_step = -1;               // step of the last checkpoint written or restarted from
  std::string last_path;             // and its file
  Clock::time_point last_time = Clock::now();

  bool due(long step) const {
    if (step == last_step) return false;
    if (interval_steps > 0 && step % interval_steps == 0) return true;
    return interval_seconds > 0 && std::chrono::duration<double>(Clock::now() - last_time).count() >= interval_seconds;
  }
};

// The bookkeeping of the loading stage, kept across a checkpoint.
struct LoadingProgress {
  long max_steps = 0;      // of the progress line
  long cracks_before = 0;  // cracks when loading began
  long start_step = 0;
  double start_time = 0;
  double peak = 0, strain_at_peak = 0, sigma1_at_peak = 0;
  std::vector<CurvePoint> curve;
  std::vector<long> curve_steps;
  std::vector<double> curve_times;
};

template <int Dim>
class LaboratoryTest {
 public:
  // Builds the simulation (the time step is checked here) and installs the joints; nothing is
  // written yet, so a refused scene leaves no output file.
  LaboratoryTest(const Scene& scene, const SpecimenData& specimen, Progress& progress, RunSummary& summary)
      : scene_(scene), progress_(progress), summary_(summary),
        particles_(particles_from_specimen<Dim>(specimen, scene.material.density)),
        sim_(particles_,
             scene.loading.mode == "brazilian"
                 ? brazilian_platens<Dim>(specimen.height, scene.walls.platen_friction)
                 : lateral_walls_for<Dim>(scene, container_walls<Dim>(scene.specimen.shape, specimen.width,
                                                                      specimen.depth, specimen.height,
                                                                      scene.walls.platen_friction,
                                                                      scene.walls.lateral_friction)),
             config_for(scene, specimen)) {
    if (scene.loading.mode == "brazilian") {
      disc_diameter_ = specimen.width;
      disc_thickness_ = brazilian_thickness(specimen);
    }
    if (scene.flat_joint.enabled) {
      const auto& fj = scene.flat_joint;
      JointInstallation how;
      how.installation_gap = sim_.config().range;
      how.bonded_fraction = fj.bonded_fraction;
      how.initial_gap = fj.gap;
      how.slit = fj.unbonded == "slit";
      how.per_element = fj.bonding == "element";
      how.seed = scene.seed;
      const JointCounts counts = sim_.install_flat_joints(how);
      summary_.joints = counts.joints;
      summary_.bonded_joints = counts.bonded_joints;
      summary_.bonds_installed = summary_.bonds_intact = counts.bonded_elements;
      // What the frames measure damage against: the bonds as installed (kernels/damage.hpp).
      installed_bonds_ = bonded_elements_per_particle<Dim>(sim_.contacts(), sim_.joints(), particles_.count);
      bonded_joint_keys_ = bonded_joint_keys<Dim>(sim_.contacts(), sim_.joints());
    }
    if (scene.fabric.enabled) fabric_ = std::make_unique<ContactFabric<Dim>>(scene.fabric.rose_bins, kLoadingAxis);
    if (scene.acoustic_emission.enabled)
      ae_.emplace(AeClassification{scene.acoustic_emission.tensile_threshold, scene.acoustic_emission.compressive_threshold});
    if (scene.membrane.enabled || scene.dic.enabled) surface_.emplace(scene, specimen, sim_, summary_.membrane_dic);
  }

  void run(bool loading, OutputFile& out, XdmfRecorder& xdmf) {
    out_ = &out;
    xdmf_ = &xdmf;
    try {
      if (stage_ == Stage::kStart) {  // a restart comes in at the stage of its checkpoint
        write_frame();
        if (loading) {
          reference();
          if (sigma3() > 0.0) stage_ = Stage::kConfining;
          else begin_loading();
        }
      }
      if (stage_ == Stage::kConfining) {
        confine();
        reference();
        begin_loading();
      }
      if (stage_ == Stage::kLoading) load();
    } catch (const RuntimeError& e) {
      throw RuntimeError(e.what() + files_after_fault());
    }
    drain_cracks();
    if (ae_) finish_acoustic_emission();
    write_frame();
  }

  // Where checkpoints go; the run checks them between steps.
  void set_checkpoints(const CheckpointSchedule& schedule) { checkpoints_ = schedule; }

  // The state of the test into / from a checkpoint (docs/checkpoint.md); load_checkpoint follows
  // the construction from the same scene and specimen, and run() then goes on where it stopped.
  void write_checkpoint() {
    const ProfilingRegion region(kOutputRegion);
    const auto begin = std::chrono::steady_clock::now();
    const auto sizes = out_->dataset_sizes();  // writes the rows so far: the file holds what is counted
    CheckpointWriter w(checkpoints_.path);
    {
      namespace fs = std::filesystem;
      auto g = w.group("run");
      w.value("fjdem_version", FJDEM_VERSION);
      w.value("backend", Kokkos::DefaultExecutionSpace::name());
      w.value("dimension", Dim);
      w.value("step", sim_.step_count());
      // The output relative to the checkpoint's folder, so that the two can move together.
      const fs::path folder = fs::absolute(checkpoints_.path).parent_path();
      w.value("output", fs::absolute(out_->path()).lexically_relative(folder).string());
      w.value("output_absolute", fs::absolute(out_->path()).string());
      w.value("output_created", out_->created());
      std::vector<std::string> keys, values;
      for (const auto& [k, v] : resolved_parameters(scene_)) {
        keys.push_back(k);
        values.push_back(v);
      }
      w.strings("scene_keys", keys);
      w.strings("scene_values", values);
    }
    {
      auto g = w.group("output");
      std::vector<std::string> names;
      std::vector<std::uint64_t> entries;
      for (const auto& [name, n] : sizes) {
        names.push_back(name);
        entries.push_back(n);
      }
      w.strings("datasets", names);
      w.vector("entries", entries);
    }
    {
      auto g = w.group("simulation");
      sim_.save_state(w);
    }
    {
      auto g = w.group("laboratory");
      save_state(w);
    }
    w.commit();
    checkpoints_.last_step = sim_.step_count();
    checkpoints_.last_path = checkpoints_.path;
    checkpoints_.last_time = std::chrono::steady_clock::now();
    last_checkpoint_bytes_ = w.bytes();
    last_checkpoint_seconds_ = std::chrono::duration<double>(checkpoints_.last_time - begin).count();
  }

  void load_checkpoint(StateReader& r) {
    {
      auto g = r.group("simulation");
      sim_.load_state(r);
    }
    auto g = r.group("laboratory");
    load_state(r);
    checkpoints_.last_step = sim_.step_count();
    checkpoints_.last_path = r.path();
  }

  std::uint64_t last_checkpoint_bytes() const { return last_checkpoint_bytes_; }
  double last_checkpoint_seconds() const { return last_checkpoint_seconds_; }

 private:
  enum class Stage : int { kStart = 0, kConfining = 1, kLoading = 2 };

  // The scalars of the test and of its summary that a checkpoint holds, named once for
  // save_state and load_state (Self const or not; Store the writer or the reader).
  template <class Self, class Store, class Visit>
  static void visit_scalars(Self& self, Store& store, Visit&& visit) {
    visit("stage_steps", self.stage_steps_);
    visit("height0", self.height0_);
    visit("axial_strain", self.axial_strain_);
    visit("lateral_strain", self.lateral_strain_);
    visit("volumetric_strain", self.volumetric_strain_);
    visit("rows", self.rows_);
    visit("loading_stage", self.loading_stage_);
    visit("last_fabric_step", self.last_fabric_step_);
    auto g = store.group("summary");
    auto& s = self.summary_;
    visit("tension_cracks", s.tension_cracks);
    visit("shear_cracks", s.shear_cracks);
    visit("bonds_intact", s.bonds_intact);
    visit("first_crack_strain", s.first_crack_strain);
    visit("max_unbalanced_ratio", s.max_unbalanced_ratio);
    visit("quasi_static_warnings", s.quasi_static_warnings);
    visit("stop_reason", s.stop_reason);
    visit("final_axial_strain", s.final_axial_strain);
    visit("peak_stress", s.peak_stress);
  }

  // The loading stage's bookkeeping; its curve samples are arrays beside these.
  template <class Loading, class Visit>
  static void visit_loading(Loading& l, Visit&& visit) {
    visit("max_steps", l.max_steps);
    visit("cracks_before", l.cracks_before);
    visit("start_step", l.start_step);
    visit("start_time", l.start_time);
    visit("peak", l.peak);
    visit("strain_at_peak", l.strain_at_peak);
    visit("sigma1_at_peak", l.sigma1_at_peak);
  }

  void save_state(StateWriter& w) const {
    auto save = [&w](const char* name, const auto& v) { w.value(name, v); };
    w.value("stage", static_cast<int>(stage_));
    visit_scalars(*this, w, save);
    w.view("x_reference", x_reference_);
    w.records("fabric_trace", fabric_trace_);
    if (ae_) {
      auto g = w.group("acoustic_emission");
      ae_->save_checkpoint(w);
    }
    if (surface_) {
      auto g = w.group("surface");
      surface_->save_checkpoint(w);
    }
    auto g = w.group("loading");
    visit_loading(loading_, save);
    w.records("curve", loading_.curve);
    w.vector("curve_steps", loading_.curve_steps);
    w.vector("curve_times", loading_.curve_times);
  }

  void load_state(StateReader& r) {
    auto load = [&r](const char* name, auto& v) { r.value_into(name, v); };
    const auto stage = r.integer("stage");
    if (stage < 0 || stage > 2) r.fail("unknown laboratory stage " + std::to_string(stage));
    stage_ = static_cast<Stage>(stage);
    visit_scalars(*this, r, load);
    x_reference_ = r.view<typename Particles<Dim>::Vectors>("x_reference", "x_reference");
    fabric_trace_ = r.records<FabricPoint>("fabric_trace");
    if (ae_) {
      auto g = r.group("acoustic_emission");
      ae_->load_checkpoint(r);
    }
    if (surface_) {
      auto g = r.group("surface");
      surface_->load_checkpoint(r);
    }
    auto g = r.group("loading");
    visit_loading(loading_, load);
    loading_.curve = r.records<CurvePoint>("curve");
    loading_.curve_steps = r.vector<long>("curve_steps");
    loading_.curve_times = r.vector<double>("curve_times");
  }

  // Between two steps of a stage: a checkpoint when one is due, and the stop that SIGINT or
  // SIGTERM asked for (after a checkpoint, with the output flushed).
  void between_steps() {
    const int signal_number = stop_signal();
    if (signal_number != 0 || checkpoints_.due(sim_.step_count())) write_checkpoint();
    if (signal_number == 0) return;
    out_->flush();
    std::string message = std::string("stopped by ") + signal_name(signal_number) + " at step " +
                          std::to_string(sim_.step_count()) + " (" + (stage_ == Stage::kLoading ? "loading" : "confining") +
                          " stage, its step " + std::to_string(stage_steps_) + "); the output \"" + out_->path() +
                          "\" holds everything up to here; ";
    char size[96];
    std::snprintf(size, sizeof size, " (%.3g MB, written in %.3g s)", last_checkpoint_bytes_ / 1e6,
                  last_checkpoint_seconds_);
    message += "checkpoint \"" + checkpoints_.path + "\"" + size + "; go on with: fjdem run " + checkpoints_.scene_path +
               " --restart " + checkpoints_.path + (scene_.overrides.empty() ? "" : " and the same --set overrides");
    throw Interrupted(message, signal_number);
  }

  // After a fault: what is left to look at and to go on from.
  std::string files_after_fault() const {
    std::string text = "; the output \"" + (out_ ? out_->path() : std::string()) + "\" holds the run up to its last flush";
    if (checkpoints_.last_step >= 0)
      text += "; the last checkpoint, \"" + checkpoints_.last_path + "\", is of step " + std::to_string(checkpoints_.last_step);
    return text;
  }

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
  SpecimenMeasure measure() const {
    SpecimenMeasure m = measure_specimen<Dim>(sim_.walls(), sim_.wall_loads());
    // Brazilian: platens only, so the axial stress is their mean force; it becomes 2F / (pi D t).
    if (disc_diameter_ > 0) m.axial_stress = brazilian_tensile_stress(m.axial_stress, disc_diameter_, disc_thickness_);
    if (surface_) m = surface_->measure(sim_, m);  // the membrane's area and pressure
    return m;
  }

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
    const ProfilingRegion region(kOutputRegion);
    auto host = [](auto view) {
      auto h = Kokkos::create_mirror_view(view);
      Kokkos::deep_copy(h, view);
      return std::vector<double>(h.data(), h.data() + h.size());
    };
    const auto& p = particles_;
    drain_cracks();  // a frame shows the cracks formed up to it (io/xdmf.hpp)
    std::vector<double> damage(p.count, 0.0);
    if (scene_.flat_joint.enabled) damage = host(particle_damage<Dim>(sim_.contacts(), sim_.joints(), installed_bonds_));
    const std::uint64_t joints = write_joint_rows();
    out_->append_row("frame_rows", {static_cast<double>(sim_.step_count()), static_cast<double>(out_->rows("cracks")),
                                    static_cast<double>(out_->rows("ae_events"))});
    // The frame's fields by name from the particles' one field list; damage is derived.
    std::vector<std::vector<double>> fields;
    for (const auto& field : frame_fields<Dim>()) {
      if (field.name == "damage") {
        fields.push_back(std::move(damage));
        continue;
      }
      Particles<Dim>::visit_fields(p, [&](const char* name, const auto& view) {
        if (field.name == name) fields.push_back(host(view));
      });
    }
    out_->append_frame(sim_.step_count(), sim_.time(), fields);
    xdmf_->add_frame(*out_, sim_.step_count(), sim_.time(), joints);
    if (fabric_) {
      const RoseHistogram rose = fabric_->rose(particles_, sim_.contacts(), sim_.joints());
      for (const auto& row : fabric_rose_rows(rose, sim_.step_count(), sim_.time())) out_->append_row("fabric_rose", row);
    }
  }

  // The joints of this frame into /joint_frames; returns how many.
  std::uint64_t write_joint_rows() {
    if (!scene_.flat_joint.enabled) return 0;
    const JointRows rows = joint_rows<Dim>(sim_.contacts(), sim_.joints(), bonded_joint_keys_);
    auto integers = [](auto view) {
      auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
      return RowValues{{}, std::vector<std::int64_t>(h.data(), h.data() + h.size())};
    };
    auto reals = [](auto view) {
      auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
      return RowValues{std::vector<double>(h.data(), h.data() + h.size()), {}};
    };
    out_->append_frame_rows("joint_frames", rows.count,
                            {integers(rows.pairs), integers(rows.state), integers(rows.bonded), reals(rows.normal_force),
                             reals(rows.shear_force)});
    return static_cast<std::uint64_t>(rows.count);
  }

  // The curve analysis and the damage stages into their tables; stage bounds also as steps and
  // times (the first loading sample at or past each strain bound), for per-stage statistics.
  void write_curve_analysis(const std::vector<long>& steps, const std::vector<double>& times,
                            const std::vector<CurvePoint>& curve, long start_step, double start_time) {
    const auto& c = summary_.curve;
    out_->append_row("curve_analysis",
                     {static_cast<double>(start_step), start_time, sigma3(), summary_.peak_stress, c.peak,
                      c.strain_at_peak, c.modulus, c.initial_modulus, c.poisson_ratio, c.compaction_strain,
                      c.crack_initiation_stress, c.crack_damage_stress, c.valid ? 1.0 : 0.0});
    if (!c.valid || curve.empty()) return;
    auto sample_at = [&](double strain) {
      std::size_t k = 0;
      while (k + 1 < curve.size() && curve[k].axial_strain < strain) ++k;
      return k;
    };
    for (std::size_t s = 0; s < c.stages.size(); ++s) {
      const auto& st = c.stages[s];
      const std::size_t from = s == 0 ? 0 : sample_at(st.strain_from);
      const std::size_t to = s + 1 == c.stages.size() ? curve.size() - 1 : sample_at(st.strain_to);
      out_->append_row("damage_stages",
                       {static_cast<double>(s + 1), st.strain_from, st.strain_to, st.stress_from, st.stress_to, st.cracks,
                        static_cast<double>(s == 0 ? start_step : steps[from]), static_cast<double>(steps[to]),
                        s == 0 ? start_time : times[from], times[to]});
    }
  }

  // One row of the fabric table; during the loading stage also a point of the summary's trace.
  void write_fabric_row(double axial_strain) {
    const auto sums = fabric_->sums(particles_, sim_.contacts(), sim_.joints());
    std::array<FabricMeasures, kFabricClasses> classes;
    for (int c = 0; c < kFabricClasses; ++c) classes[c] = fabric_measures(sums[c], Dim, fabric_->loading_axis());
    out_->append_row("fabric", fabric_row(Dim, sim_.step_count(), sim_.time(), axial_strain, classes));
    last_fabric_step_ = sim_.step_count();
    if (loading_stage_) fabric_trace_.push_back(fabric_point(axial_strain, classes));
  }

  // The summary's fabric: the first and last rows of the loading stage and the row nearest the peak.
  void summarise_fabric(double strain_at_peak) {
    if (sim_.step_count() != last_fabric_step_) write_fabric_row(axial_strain_);
    auto& f = summary_.fabric;
    f.enabled = true;
    f.start = fabric_trace_.front();
    f.end = fabric_trace_.back();
    f.peak = *std::min_element(fabric_trace_.begin(), fabric_trace_.end(), [&](const FabricPoint& a, const FabricPoint& b) {
      return std::fabs(a.axial_strain - strain_at_peak) < std::fabs(b.axial_strain - strain_at_peak);
    });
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
    const ProfilingRegion region(kOutputRegion);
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
    if (fabric_ && rows_ % scene_.fabric.interval == 0) write_fabric_row(axial_strain_);
    if (ae_) {
      if (loading_stage_) ae_->strain().add(sim_.step_count(), axial_strain_);
      record_acoustic_emission(false);
    }
    if (surface_) surface_->sample(*out_, sim_, axial_strain_, m, loading_stage_);
    return m;
  }

  // Finished acoustic-emission events (with `all`, the open ones too) into the ae_events table.
  void record_acoustic_emission(bool all) {
    const ProfilingRegion region(kAeRegion);
    for (const auto& row : ae_->add(sim_.drain_ae_events(all))) out_->append_row("ae_events", row);
  }

  // End of run: the last events, their damage stages (known once the curve is analysed), statistics.
  void finish_acoustic_emission() {
    record_acoustic_emission(true);
    out_->overwrite_column("ae_events", "damage_stage", ae_->assign_stages(summary_.curve));
    const auto& params = scene_.acoustic_emission;
    summary_.acoustic_emission = analyse_catalogue(ae_->events(), params.magnitude_bin, params.window_events);
    summary_.acoustic_emission.peak_held = sim_.ae_peak_events_held();
  }

  // Isotropic confinement: every wall servo-controlled to sigma3.
  void confine() {
    const auto& ld = scene_.loading;
    const double target = sigma3();
    progress_.begin("confining", ld.max_confinement_steps);
    for (long s = stage_steps_ + 1; s <= ld.max_confinement_steps; ++s) {
      stage_steps_ = s - 1;
      between_steps();
      if (surface_ && surface_->holds_lateral())
        surface_->servo_platens(sim_, target, ld.servo_gain, max_wall_speed());
      else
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

  // The start of the loading stage: the platens set moving, the curve's bookkeeping begun.
  void begin_loading() {
    const auto& ld = scene_.loading;
    auto& walls = sim_.walls();
    for (int w : {kBottomPlaten, kTopPlaten}) walls.wall[w].velocity = ld.platen_speed * walls.wall[w].normal;
    loading_ = LoadingProgress{};
    loading_.max_steps =
        static_cast<long>(std::ceil(ld.max_axial_strain * height0_ / (2.0 * ld.platen_speed * sim_.dt())));
    loading_.cracks_before = summary_.tension_cracks + summary_.shear_cracks;
    loading_.start_step = sim_.step_count();
    loading_.start_time = sim_.time();
    summary_.stop_reason = "maximum axial strain reached (loading.max_axial_strain)";
    loading_stage_ = true;
    if (ae_) ae_->strain().add(sim_.step_count(), 0.0);  // axial strain counts from here
    if (fabric_) write_fabric_row(0.0);  // the start of loading: the strain is counted from here
    if (surface_) surface_->begin_loading(particles_, sim_, *out_);  // the DIC's reference
    stage_ = Stage::kLoading;
    stage_steps_ = 0;
  }

  // Platens at constant speed while the lateral walls hold sigma3, until the stop rule. A restart
  // comes in here with the bookkeeping of begin_loading() restored from its checkpoint.
  void load() {
    const auto& ld = scene_.loading;
    const long cracks_before = loading_.cracks_before;
    auto& curve = loading_.curve;
    auto& curve_steps = loading_.curve_steps;
    auto& curve_times = loading_.curve_times;
    const long start_step = loading_.start_step;
    const double start_time = loading_.start_time;
    double& peak = loading_.peak;
    double& strain_at_peak = loading_.strain_at_peak;
    double& sigma1_at_peak = loading_.sigma1_at_peak;
    progress_.begin("loading", loading_.max_steps);
    for (long s = stage_steps_ + 1;; ++s) {
      stage_steps_ = s - 1;
      between_steps();
      servo_walls(sim_.walls(), sim_.wall_loads(), sigma3(), ld.servo_gain, sim_.dt(), max_wall_speed(), false);
      sim_.step();
      after_step(s);
      if (surface_) surface_->after_loading_step(s, particles_, sim_, *out_);
      if (s % scene_.output.sample_interval != 0) continue;
      const auto m = sample();
      const double deviator = m.axial_stress - m.lateral_stress;
      const double cracks = summary_.tension_cracks + summary_.shear_cracks - cracks_before;
      if (cracks > 0 && summary_.first_crack_strain < 0) summary_.first_crack_strain = axial_strain_;
      curve.push_back({axial_strain_, lateral_strain_, volumetric_strain_, deviator, cracks});
      curve_steps.push_back(sim_.step_count());
      curve_times.push_back(sim_.time());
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
      // A bonded specimen first seats on the platens (the load can drop as contacts rearrange,
      // more so a Brazilian disc or a soft gapped network): a drop counts once it has cracked.
      const bool failing = !scene_.flat_joint.enabled || cracks > 0;
      if (failing && peak > 0.0 && deviator < ld.stop_fraction * peak && axial_strain_ > 1.05 * strain_at_peak) {
        summary_.stop_reason = "post-peak stress below loading.stop_fraction of the peak";
        break;
      }
      if (axial_strain_ >= ld.max_axial_strain) break;
    }
    progress_.end();
    summary_.peak_stress = sigma1_at_peak;
    summary_.curve = analyse_curve(curve, scene_.loading.compaction_strain);
    write_curve_analysis(curve_steps, curve_times, curve, start_step, start_time);
    if (fabric_) summarise_fabric(strain_at_peak);
    if (surface_) surface_->finish(summary_.curve, *out_);
  }

 public:
  const Simulation<Dim>& simulation() const { return sim_; }

 private:
  const Scene& scene_;
  OutputFile* out_ = nullptr;
  XdmfRecorder* xdmf_ = nullptr;
  Kokkos::View<int*> installed_bonds_;                 // bonded elements per particle at installation
  Kokkos::View<std::uint64_t*> bonded_joint_keys_;     // pairs installed bonded (kernels/damage.hpp)
  Progress& progress_;
  RunSummary& summary_;
  Particles<Dim> particles_;
  Simulation<Dim> sim_;
  double height0_ = 0;
  double disc_diameter_ = 0, disc_thickness_ = 0;  // Brazilian test only (lab/brazilian.hpp)
  typename Particles<Dim>::Vectors x_reference_;  // positions at the start of the stage
  double axial_strain_ = 0, lateral_strain_ = 0, volumetric_strain_ = 0;
  long rows_ = 0;
  static constexpr int kLoadingAxis = Dim - 1;  // lab/specimen.hpp: y in 2D, z in 3D
  std::unique_ptr<ContactFabric<Dim>> fabric_;  // only when the scene asks for fabric
  bool loading_stage_ = false;
  long last_fabric_step_ = -1;
  std::vector<FabricPoint> fabric_trace_;  // loading stage
  std::optional<AeCatalogue> ae_;          // only when the scene asks for acoustic emission
  std::optional<LaboratorySurface<Dim>> surface_;  // only when the scene asks for a membrane or DIC
  Stage stage_ = Stage::kStart;
  long stage_steps_ = 0;                   // steps of the current stage done
  LoadingProgress loading_;
  CheckpointSchedule checkpoints_;
  std::uint64_t last_checkpoint_bytes_ = 0;
  double last_checkpoint_seconds_ = 0;
};

std::string checkpoint_path(const Scene& scene, const std::string& output) {
  return scene.checkpoint.file.empty() ? default_checkpoint_path(output) : scene.checkpoint.file;
}

CheckpointSchedule checkpoint_schedule(const Scene& scene, const std::string& output) {
  CheckpointSchedule c;
  c.path = checkpoint_path(scene, output);
  c.scene_path = scene.source_name;
  c.interval_steps = scene.checkpoint.interval_steps;
  c.interval_seconds = 60.0 * scene.checkpoint.interval_minutes;
  return c;
}

// At least the bytes a run writes: the output (specimen, frames, table rows) and a checkpoint.
// Frames and rows are counted with the largest time step the particles allow (the real one is
// smaller), contacts with typical pairs per particle (docs/checkpoint.md).
template <int Dim>
std::pair<double, double> estimated_bytes(const Scene& scene, const RunOptions& options, std::size_t particles) {
  const auto& sp = scene.specimen;
  const double n = static_cast<double>(particles);
  const double pairs = n * (Dim == 2 ? 3.0 : 7.0);  // listed pairs per particle (touching and within the skin)
  const auto& fj = scene.flat_joint;
  const double elements = fj.enabled ? (Dim == 2 ? fj.elements : fj.rings * fj.sectors) : 0.0;
  constexpr int spin = kSpinDim<Dim>;
  const double checkpoint = n * (8.0 * (5 * Dim + 2 * spin + 4 + kMaxWalls * Dim) + 4) +
                            pairs * (8.0 * (3 * Dim + 2 * spin + 2) + 28 + elements * (20.0 + 8 * (Dim - 1)));
  const double r_min = 2.0 * sp.mean_radius / (1.0 + sp.radius_ratio);
  const ContactLaw law = loading_config(scene, r_min).law;
  const double mass = scene.material.density * particle_volume<Dim>(r_min);
  const double largest_dt = scene.time.safety * std::sqrt(mass / wall_normal_stiffness<Dim>(r_min, law));
  const bool loads = !options.pack_only && scene.loading.mode != "none";
  const double steps =
      loads ? scene.loading.max_axial_strain * sp.height / (2.0 * scene.loading.platen_speed * largest_dt) : 0.0;
  const double frames = 2.0 + (scene.output.frame_interval > 0 ? steps / scene.output.frame_interval : 0.0);
  const double frame = n * 8.0 * (3 * Dim + spin + 2) + (fj.enabled ? 0.5 * pairs * 48.0 : 0.0);
  const double rows = steps / scene.output.sample_interval * 8.0 * time_series_columns().size();
  const double output = n * (Dim + 1) * 8.0 + frames * frame + rows + 65536.0;
  return {output, checkpoint};
}

// Before any step runs: the output and the checkpoint can be created where they go, and there
// is room for them (a checkpoint needs twice its size while the new one replaces the old).
template <int Dim>
void check_run_files(const Scene& scene, const RunOptions& options, const std::string& output,
                     std::size_t particles, bool restart) {
  const auto [output_bytes, checkpoint_bytes] = estimated_bytes<Dim>(scene, options, particles);
  const std::string key = options.output.empty() ? "output.file" : "--output";
  check_writable(key, output, restart ? 0 : static_cast<std::uint64_t>(output_bytes));
  if (!options.pack_only)
    check_writable("checkpoint.file", checkpoint_path(scene, output), static_cast<std::uint64_t>(2.0 * checkpoint_bytes));
}

// The checkpoint a run goes on from, checked against the scene; sets the output to append to.
struct RestartPoint {
  std::unique_ptr<CheckpointReader> reader;
  std::map<std::string, std::uint64_t> sizes;  // of the output's datasets at the checkpoint
  std::string output_created;
  long step = 0;
};

RestartPoint open_restart(const Scene& scene, const RunOptions& options, std::string& output) {
  namespace fs = std::filesystem;
  RestartPoint point;
  point.reader = std::make_unique<CheckpointReader>(options.restart);
  StateReader& r = *point.reader;
  {
    auto g = r.group("run");
    if (r.integer("dimension") != scene.dimension)
      r.fail("written by a " + std::to_string(r.integer("dimension")) + "D run, the scene is " +
             std::to_string(scene.dimension) + "D");
    const auto keys = r.strings("scene_keys"), values = r.strings("scene_values");
    std::map<std::string, std::string> saved;
    for (std::size_t k = 0; k < keys.size() && k < values.size(); ++k) saved[keys[k]] = values[k];
    for (const auto& [key, value] : resolved_parameters(scene)) {
      if (free_at_restart(key)) continue;
      auto it = saved.find(key);
      const std::string was = it == saved.end() ? std::string("not set (another fjdem version?)") : it->second;
      if (it == saved.end() || it->second != value)
        throw InputError("--restart \"" + options.restart + "\": the scene is not the one the checkpoint was taken with: " +
                         key + " = " + value + " here, " + was + " in the checkpoint (only checkpoint.*, faults.*, "
                         "output.file and output.progress_interval may change)");
    }
    // The output: --output when given, else where it lay beside the checkpoint, else where it was.
    if (options.output.empty()) {
      const fs::path beside = fs::absolute(options.restart).parent_path() / r.text("output");
      std::error_code ec;
      output = fs::exists(beside, ec) ? beside.lexically_normal().string() : r.text("output_absolute");
    }
    point.output_created = r.text("output_created");
    point.step = r.integer("step");
  }
  auto g = r.group("output");
  const auto names = r.strings("datasets");
  const auto entries = r.vector<std::uint64_t>("entries");
  if (names.size() != entries.size()) r.fail("/output/datasets and /output/entries differ in length");
  for (std::size_t k = 0; k < names.size(); ++k) point.sizes[names[k]] = entries[k];
  return point;
}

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

  StopSignals stop_signals;  // SIGINT, SIGTERM: a checkpoint, then a clean stop (docs/checkpoint.md)
  const bool restart = !options.restart.empty();
  RestartPoint restart_point;
  if (restart) restart_point = open_restart(scene, options, summary.output_file);
  const CheckpointSchedule checkpoints = checkpoint_schedule(scene, summary.output_file);
  // The files are checked before any step: before packing, or once the specimen is read.
  const bool packs = !restart && scene.specimen.load_from.empty();
  if (packs) check_run_files<Dim>(scene, options, summary.output_file, draw_radii(scene).size(), false);
  SpecimenData specimen = restart ? read_specimen(summary.output_file)  // the specimen the run began with
                          : packs ? pack_specimen<Dim>(scene, progress)
                                  : read_specimen(scene.specimen.load_from);
  if (!packs) check_run_files<Dim>(scene, options, summary.output_file, specimen.count(), restart);
  if (scene.loading.mode == "brazilian" && !options.pack_only && !restart) specimen = brazilian_disc(specimen);
  summary.particles = specimen.count();
  summary.porosity = specimen.porosity;
  summary.coordination = specimen.coordination;
  summary.locked_in_stress = specimen.locked_in_stress;
  summary.mean_overlap_ratio = specimen.mean_overlap_ratio;
  summary.floaters_removed = specimen.floaters_removed;

  LaboratoryTest<Dim> test(scene, specimen, progress, summary);
  test.set_checkpoints(checkpoints);
  OutputFile out = restart ? OutputFile(summary.output_file, restart_point.sizes)
                           : OutputFile(summary.output_file, scene, run_info());
  if (restart && out.created() != restart_point.output_created)
    throw InputError("--restart \"" + options.restart + "\": the output \"" + summary.output_file +
                     "\" is not the file the checkpoint was taken with (created " + out.created() + ", not " +
                     restart_point.output_created + ")");
  out.write_specimen(specimen);
  out.define_table("time_series", time_series_columns());
  out.define_table("cracks", crack_columns());
  out.define_table("curve_analysis", curve_analysis_columns());
  out.define_table("damage_stages", damage_stage_columns());
  if (scene.flat_joint.enabled) out.define_frame_rows("joint_frames", joint_frame_fields());
  if (scene.acoustic_emission.enabled) out.define_table("ae_events", ae_event_columns());
  if (scene.fabric.enabled) {
    out.define_table("fabric", fabric_columns(Dim));
    out.define_table("fabric_rose", fabric_rose_columns(Dim));
  }
  define_surface_outputs(out, scene);
  out.define_table("frame_rows", frame_row_columns());
  out.define_frames(specimen.count(), frame_fields<Dim>());
  out.start();

  XdmfRecorder xdmf(out, Dim, specimen.count(), frame_fields<Dim>(), scene.flat_joint.enabled);
  if (restart) {
    test.load_checkpoint(*restart_point.reader);
    xdmf.resume(out);  // the frames written before the checkpoint
    summary.restarted_from_step = restart_point.step;
  }
  test.run(!options.pack_only && scene.loading.mode != "none", out, xdmf);
  summary.checkpoint_file = checkpoints.path;
  summary.checkpoint_bytes = test.last_checkpoint_bytes();
  summary.checkpoint_seconds = test.last_checkpoint_seconds();
  xdmf.update(out);
  out.close();
  xdmf.write();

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
