#include "lab/laboratory_test.hpp"

#include <algorithm>
#include <cmath>

#include "analysis/ae_catalogue.hpp"
#include "core/errors.hpp"
#include "core/profiling.hpp"
#include "io/checkpoint.hpp"
#include "lab/brazilian.hpp"
#include "lab/platen_servo.hpp"
#include "core/transfer.hpp"

namespace fjdem {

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

JointInstallation joint_installation(const Scene& scene, double installation_gap) {
  const auto& fj = scene.flat_joint;
  JointInstallation how;
  how.installation_gap = installation_gap;
  how.bonded_fraction = fj.bonded_fraction;
  how.initial_gap = fj.gap;
  how.slit = fj.unbonded == "slit";
  how.per_element = fj.bonding == "element";
  how.seed = scene.seed;
  return how;
}

template <int Dim>
SimulationConfig laboratory_config(const Scene& scene, const SpecimenData& specimen) {
  const double smallest = *std::min_element(specimen.radius.begin(), specimen.radius.end());
  SimulationConfig config = loading_config(scene, smallest);
  const double extent[3] = {specimen.width, Dim == 3 ? specimen.depth : specimen.height, specimen.height};
  for (int k = 0; k < Dim; ++k) {
    config.bounds_lo[k] = -0.5 * extent[k];
    config.bounds_hi[k] = 1.5 * extent[k];
  }
  return config;
}

template SimulationConfig laboratory_config<2>(const Scene&, const SpecimenData&);
template SimulationConfig laboratory_config<3>(const Scene&, const SpecimenData&);

namespace {

// The loading stage's bookkeeping; its curve samples are arrays beside these.
template <class Loading, class Visit>
void visit_loading(Loading& l, Visit&& visit) {
  visit("max_steps", l.max_steps);
  visit("cracks_before", l.cracks_before);
  visit("start_step", l.start_step);
  visit("start_time", l.start_time);
  visit("peak", l.peak);
  visit("strain_at_peak", l.strain_at_peak);
  visit("sigma1_at_peak", l.sigma1_at_peak);
}

}  // namespace

void LoadingProgress::save_checkpoint(StateWriter& w) const {
  visit_loading(*this, [&w](const char* name, const auto& v) { w.value(name, v); });
  w.records("curve", curve);
  w.vector("curve_steps", curve_steps);
  w.vector("curve_times", curve_times);
  w.vector("curve_unbalanced", curve_unbalanced);
}

void LoadingProgress::load_checkpoint(StateReader& r) {
  visit_loading(*this, [&r](const char* name, auto& v) { r.value_into(name, v); });
  curve = r.records<CurvePoint>("curve");
  curve_steps = r.vector<long>("curve_steps");
  curve_times = r.vector<double>("curve_times");
  curve_unbalanced = r.vector<double>("curve_unbalanced");
}

void count_quasi_static_warnings(const LoadingProgress& loading, double limit, RunSummary& summary) {
  const auto& curve = loading.curve;
  const auto peak = std::max_element(curve.begin(), curve.end(), [](const CurvePoint& a, const CurvePoint& b) {
    return a.deviator < b.deviator;
  });
  double highest = 0.0;
  for (auto p = curve.begin(); p != curve.end() && p <= peak; ++p) {
    if (p->deviator < highest) continue;  // rising samples only: failure itself is dynamic
    highest = p->deviator;
    if (highest < kSeatingFraction * peak->deviator) continue;
    const double ratio = loading.curve_unbalanced[p - curve.begin()];
    summary.max_unbalanced_ratio = std::max(summary.max_unbalanced_ratio, ratio);
    if (ratio > limit) ++summary.quasi_static_warnings;
  }
}

template <int Dim>
typename LaboratoryTest<Dim>::Start LaboratoryTest<Dim>::start_of(const Scene& scene, const SpecimenData& specimen,
                                                                  const HaloMaker* halos,
                                                                  const std::vector<int>& restart_ids) {
  Start start{particles_from_specimen<Dim>(specimen, scene.material.density), laboratory_config<Dim>(scene, specimen),
              nullptr};
  if (!halos) return start;
  // Every rank lists pairs with the whole model's skin (the default follows the particles a
  // simulation holds) and holds the ghosts within a listed pair's reach.
  SimulationConfig& config = start.config;
  config.skin = kDefaultSkinRadii * mean_radius(start.particles);
  const double largest = *std::max_element(specimen.radius.begin(), specimen.radius.end());
  start.halo = halos->make(start.particles, 2.0 * largest + config.range + config.skin, restart_ids);
  start.particles = start.halo->local_particles();
  return start;
}

template <int Dim>
LaboratoryTest<Dim>::LaboratoryTest(const Scene& scene, const SpecimenData& specimen, Progress& progress,
                                    RunSummary& summary, const HaloMaker* halos, const std::vector<int>& restart_ids)
    : LaboratoryTest(scene, specimen, progress, summary, start_of(scene, specimen, halos, restart_ids)) {}

template <int Dim>
LaboratoryTest<Dim>::LaboratoryTest(const Scene& scene, const SpecimenData& specimen, Progress& progress,
                                    RunSummary& summary, const Start& start)
    : scene_(scene), progress_(progress), summary_(summary),
      sim_(start.particles,
           scene.loading.mode == "brazilian"
               ? brazilian_platens<Dim>(specimen.height, scene.walls.platen_friction)
               : lateral_walls_for<Dim>(scene, container_walls<Dim>(scene.specimen.shape, specimen.width,
                                                                    specimen.depth, specimen.height,
                                                                    scene.walls.platen_friction,
                                                                    scene.walls.lateral_friction)),
           start.config, start.halo),
      recorder_(scene, sim_, summary) {
  if (scene.loading.mode == "brazilian") {
    disc_diameter_ = specimen.width;
    disc_thickness_ = brazilian_thickness(specimen);
  }
  if (scene.flat_joint.enabled) {
    const JointCounts counts = sim_.install_flat_joints(joint_installation(scene, sim_.config().range));
    summary_.joints = counts.joints;
    summary_.bonded_joints = counts.bonded_joints;
    summary_.bonds_installed = summary_.bonds_intact = counts.bonded_elements;
    recorder_.remember_installed_bonds();
  }
  if (scene.membrane.enabled || scene.dic.enabled) surface_.emplace(scene, specimen, sim_, summary_.membrane_dic);
}

template <int Dim>
void LaboratoryTest<Dim>::run(bool loading, OutputFile* out, XdmfRecorder* xdmf) {
  recorder_.attach(out, xdmf);
  try {
    if (stage_ == Stage::kStart) {  // a restart comes in at the stage of its checkpoint
      recorder_.write_frame();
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
    throw RuntimeError(e.what() + recorder_.files_after_fault());
  }
  recorder_.finish();
}

template <int Dim>
void LaboratoryTest<Dim>::write_checkpoint() {
  recorder_.write_checkpoint([this](StateWriter& w) { save_state(w); });
}

template <int Dim>
void LaboratoryTest<Dim>::load_checkpoint(StateReader& r) {
  {
    auto g = r.group("simulation");
    sim_.load_state(r);
  }
  auto g = r.group("laboratory");
  load_state(r);
  recorder_.resumed_from(r.path());
}

template <int Dim>
template <class Self, class Store, class Visit>
void LaboratoryTest<Dim>::visit_scalars(Self& self, Store& store, Visit&& visit) {
  visit("stage_steps", self.stage_steps_);
  visit("height0", self.height0_);
  visit("axial_strain", self.axial_strain_);
  visit("lateral_strain", self.lateral_strain_);
  visit("volumetric_strain", self.volumetric_strain_);
  Recorder<Dim>::visit_scalars(self.recorder_, visit);  // rows, loading_stage, last_fabric_step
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

template <int Dim>
void LaboratoryTest<Dim>::save_state(StateWriter& w) const {
  auto save = [&w](const char* name, const auto& v) { w.value(name, v); };
  w.value("stage", static_cast<int>(stage_));
  visit_scalars(*this, w, save);
  w.view("x_reference", x_reference_);
  recorder_.save_state(w);  // fabric_trace, acoustic_emission
  if (surface_) {
    auto g = w.group("surface");
    surface_->save_checkpoint(w);
  }
  auto g = w.group("loading");
  loading_.save_checkpoint(w);
}

template <int Dim>
void LaboratoryTest<Dim>::load_state(StateReader& r) {
  auto load = [&r](const char* name, auto& v) { r.value_into(name, v); };
  const auto stage = r.integer("stage");
  if (stage < 0 || stage > 2) r.fail("unknown laboratory stage " + std::to_string(stage));
  stage_ = static_cast<Stage>(stage);
  visit_scalars(*this, r, load);
  x_reference_ = r.view<typename Particles<Dim>::Vectors>("x_reference", "x_reference");
  recorder_.load_state(r);  // fabric_trace, acoustic_emission
  if (surface_) {
    auto g = r.group("surface");
    surface_->load_checkpoint(r);
  }
  auto g = r.group("loading");
  loading_.load_checkpoint(r);
}

template <int Dim>
void LaboratoryTest<Dim>::between_steps() {
  int signal_number = stop_signal();
  bool due = recorder_.checkpoint_due();
  if (HaloHook<Dim>* halo = sim_.halo()) {
    // Every rank checkpoints and stops at the same step: a checkpoint is due when it is due on
    // one rank (its clock), a stop when one of them saw the signal (mpirun passes it to each).
    const int agreed = static_cast<int>(halo->max_over_ranks(2 * signal_number + (due ? 1 : 0)));
    signal_number = agreed / 2;
    due = agreed % 2 == 1;
  }
  if (signal_number != 0 || due) write_checkpoint();
  if (signal_number == 0) return;
  recorder_.stop(signal_number, std::string(stage_ == Stage::kLoading ? "loading" : "confining") +
                                    " stage, its step " + std::to_string(stage_steps_));
}

template <int Dim>
SpecimenMeasure LaboratoryTest<Dim>::measure() const {
  SpecimenMeasure m = measure_specimen<Dim>(sim_.walls(), sim_.wall_loads());
  // Brazilian: platens only, so the axial stress is their mean force; it becomes 2F / (pi D t).
  if (disc_diameter_ > 0) m.axial_stress = brazilian_tensile_stress(m.axial_stress, disc_diameter_, disc_thickness_);
  if (surface_) m = surface_->measure(sim_, m);  // the membrane's area and pressure
  return m;
}

template <int Dim>
void LaboratoryTest<Dim>::after_step(long stage_step) {
  progress_.update(stage_step, sim_.time());
  const int every = scene_.output.frame_interval;
  if (every > 0 && sim_.step_count() % every == 0) {
    sim_.settle_checks();  // no frame of a state that failed its check
    recorder_.write_frame();
  }
}

template <int Dim>
void LaboratoryTest<Dim>::reference() {
  height0_ = measure().height;
  const auto& p = sim_.particles();
  if (const HaloHook<Dim>* halo = sim_.halo()) {
    const std::vector<int>& owned = halo->owned_rows();
    x_reference_ = typename Particles<Dim>::Vectors("x_reference", owned.size());
    copy_rows(p.x, owned, x_reference_, first_rows(owned.size()));
    return;
  }
  x_reference_ = typename Particles<Dim>::Vectors("x_reference", p.count);
  Kokkos::deep_copy(x_reference_, p.x);
}

template <int Dim>
typename LaboratoryTest<Dim>::Sampled LaboratoryTest<Dim>::sample() {
  const ProfilingRegion region(kOutputRegion);
  recorder_.drain_cracks();
  const auto m = measure();
  const auto e = sim_.energy();
  axial_strain_ = (height0_ - m.height) / height0_;
  lateral_strain_ = particle_lateral_strain<Dim>(sim_.particles(), x_reference_, sim_.halo());
  volumetric_strain_ = axial_strain_ + (Dim - 1) * lateral_strain_;  // small strains
  const double unbalanced = recorder_.sample(m, e, axial_strain_, lateral_strain_, volumetric_strain_);
  if (surface_) surface_->sample(recorder_.out(), sim_, axial_strain_, m, recorder_.loading_stage());
  return {m, unbalanced};
}

template <int Dim>
void LaboratoryTest<Dim>::confine() {
  const auto& ld = scene_.loading;
  const double target = sigma3();
  progress_.begin("confining", ld.max_confinement_steps);
  for (long s = stage_steps_ + 1; s <= ld.max_confinement_steps; ++s) {
    stage_steps_ = s - 1;
    between_steps();
    sim_.begin_step();  // the servo steers by the loads this read back
    if (surface_ && surface_->holds_lateral())
      surface_->servo_platens(sim_, target, ld.servo_gain, max_wall_speed());
    else
      servo_walls(sim_.walls(), sim_.wall_loads(), target, ld.servo_gain, sim_.dt(), max_wall_speed(), true);
    sim_.finish_step();
    after_step(s);
    if (s % scene_.output.sample_interval != 0) continue;
    const auto [m, unbalanced] = sample();
    const double tol = ld.confinement_tolerance * target;
    if (std::fabs(m.axial_stress - target) < tol && std::fabs(m.lateral_stress - target) < tol &&
        unbalanced < ld.quasi_static_limit) {
      progress_.end();
      return;
    }
  }
  progress_.end();
  throw RuntimeError("confinement did not reach loading.confining_stress = " + std::to_string(target) +
                     " Pa within loading.max_confinement_steps = " + std::to_string(ld.max_confinement_steps));
}

template <int Dim>
double LaboratoryTest<Dim>::crossing_time() const {
  const auto& mat = scene_.material;
  return height0_ / s_wave_speed(Dim, mat.effective_modulus, mat.stiffness_ratio, mat.density, scene_.specimen.porosity);
}

template <int Dim>
void LaboratoryTest<Dim>::set_platen_speed(double speed) {
  auto& walls = sim_.walls();
  for (int w : {kBottomPlaten, kTopPlaten}) walls.wall[w].velocity = speed * walls.wall[w].normal;
}

template <int Dim>
void LaboratoryTest<Dim>::begin_loading() {
  const auto& ld = scene_.loading;
  set_platen_speed(ld.platen_speed);
  loading_ = LoadingProgress{};
  loading_.max_steps =
      static_cast<long>(std::ceil(ld.max_axial_strain * height0_ / (2.0 * slowest_platen_speed(ld) * sim_.dt())));
  loading_.cracks_before = summary_.tension_cracks + summary_.shear_cracks;
  loading_.start_step = sim_.step_count();
  loading_.start_time = sim_.time();
  summary_.stop_reason = "maximum axial strain reached (loading.max_axial_strain)";
  recorder_.begin_loading();
  if (surface_) surface_->begin_loading(sim_.particles(), sim_, recorder_.out());  // the DIC's reference
  stage_ = Stage::kLoading;
  stage_steps_ = 0;
}

template <int Dim>
void LaboratoryTest<Dim>::load() {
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
  const TransferCounts transfers_before = transfer_counts();
  const long steps_before = sim_.step_count();
  // Lateral walls hold sigma3 by a host servo on their forces, which the step's report brings.
  const bool lateral_walls = sim_.walls().count > kFirstLateralWall;
  for (long s = stage_steps_ + 1;; ++s) {
    stage_steps_ = s - 1;
    between_steps();
    sim_.begin_step();
    if (lateral_walls)
      servo_walls(sim_.walls(), sim_.wall_loads(), sigma3(), ld.servo_gain, sim_.dt(), max_wall_speed(), false);
    sim_.finish_step();
    after_step(s);
    if (surface_) surface_->after_loading_step(s, sim_.particles(), sim_, recorder_.out());
    if (s % scene_.output.sample_interval != 0) continue;
    const auto [m, unbalanced] = sample();
    const double deviator = m.axial_stress - m.lateral_stress;
    const double cracks = summary_.tension_cracks + summary_.shear_cracks - cracks_before;
    if (cracks > 0 && summary_.first_crack_strain < 0) summary_.first_crack_strain = axial_strain_;
    const double rate = crack_rate(cracks - (curve.empty() ? 0.0 : curve.back().cracks), summary_.bonds_installed,
                                   sim_.time() - (curve_times.empty() ? start_time : curve_times.back()),
                                   crossing_time());
    set_platen_speed(adapted_platen_speed(ld, platen_speed(sim_.walls()), rate));
    curve.push_back({axial_strain_, lateral_strain_, volumetric_strain_, deviator, cracks});
    curve_steps.push_back(sim_.step_count());
    curve_times.push_back(sim_.time());
    loading_.curve_unbalanced.push_back(unbalanced);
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
  summary_.loading_steps = sim_.step_count() - steps_before;
  summary_.loading_readbacks = transfer_counts().readbacks - transfers_before.readbacks;
  summary_.loading_copies_to_host = transfer_counts().to_host - transfers_before.to_host;
  summary_.loading_copies_to_device = transfer_counts().to_device - transfers_before.to_device;
  summary_.peak_stress = sigma1_at_peak;
  count_quasi_static_warnings(loading_, ld.quasi_static_limit, summary_);
  summary_.curve = analyse_curve(curve, scene_.loading.compaction_strain);
  recorder_.write_curve_analysis(curve_steps, curve_times, curve, start_step, start_time, sigma3());
  recorder_.summarise_fabric(axial_strain_, strain_at_peak);
  if (surface_) surface_->finish(summary_.curve, recorder_.out());
}

template class LaboratoryTest<2>;
template class LaboratoryTest<3>;

}  // namespace fjdem
