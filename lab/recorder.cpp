#include "lab/recorder.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <tuple>

#include "analysis/bvalue.hpp"
#include "core/profiling.hpp"
#include "io/checkpoint.hpp"
#include "kernels/damage.hpp"
#include "kernels/flat_joint.hpp"
#include "lab/tables.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace {

const char* signal_name(int signal_number) {
  return signal_number == SIGINT ? "SIGINT" : signal_number == SIGTERM ? "SIGTERM" : "a signal";
}

// Every rank's cracks, on every rank (their counts steer the platens), in the single process's
// order: by step, then by pair and element, as its contact list records them.
template <int Dim>
std::vector<Crack> gathered_cracks(HaloHook<Dim>& halo, const std::vector<Crack>& mine) {
  constexpr int kRow = 9;
  std::vector<double> rows;
  for (const Crack& c : mine)
    rows.insert(rows.end(), {static_cast<double>(c.step), c.time, static_cast<double>(c.type), c.position[0],
                             c.position[1], c.position[2], static_cast<double>(c.first),
                             static_cast<double>(c.second), static_cast<double>(c.element)});
  const std::vector<double> all = halo.gather(rows, true);
  std::vector<Crack> cracks;
  for (std::size_t r = 0; r + kRow <= all.size(); r += kRow) {
    const double* v = &all[r];
    Crack c{};
    c.step = static_cast<long>(v[0]);
    c.time = v[1];
    c.type = static_cast<int>(v[2]);
    for (int k = 0; k < 3; ++k) c.position[k] = v[3 + k];
    c.first = static_cast<int>(v[6]);
    c.second = static_cast<int>(v[7]);
    c.element = static_cast<int>(v[8]);
    cracks.push_back(c);
  }
  std::sort(cracks.begin(), cracks.end(), [](const Crack& a, const Crack& b) {
    return std::tie(a.step, a.first, a.second, a.element) < std::tie(b.step, b.first, b.second, b.element);
  });
  return cracks;
}

}  // namespace

std::string rank_checkpoint_path(const std::string& path, long step, int rank) {
  return path + ".step" + std::to_string(step) + ".rank" + std::to_string(rank);
}

template <int Dim>
Recorder<Dim>::Recorder(const Scene& scene, Simulation<Dim>& sim, RunSummary& summary)
    : scene_(scene), sim_(sim), summary_(summary) {
  if (scene.fabric.enabled) fabric_ = std::make_unique<ContactFabric<Dim>>(scene.fabric.rose_bins, kLoadingAxis);
  if (scene.acoustic_emission.enabled)
    ae_.emplace(AeClassification{scene.acoustic_emission.tensile_threshold, scene.acoustic_emission.compressive_threshold});
}

template <int Dim>
void Recorder<Dim>::attach(OutputFile* out, XdmfRecorder* xdmf) {
  out_ = out;
  xdmf_ = xdmf;
}

template <int Dim>
void Recorder<Dim>::remember_installed_bonds() {
  installed_bonds_ = bonded_elements_per_particle<Dim>(sim_.contacts(), sim_.joints(), sim_.particles().count);
  bonded_joint_keys_ = bonded_joint_keys<Dim>(sim_.contacts(), sim_.joints());
  const HaloHook<Dim>* halo = sim_.halo();
  if (!halo) return;
  // A rebuild renumbers a rank's particles: what lasts is kept by owned row and by global id.
  const std::vector<int>& owned = halo->owned_rows();
  Kokkos::View<int*> installed("installed_bonds", owned.size());
  copy_rows(installed_bonds_, owned, installed, first_rows(owned.size()));
  installed_bonds_ = installed;
  const auto id = mirror_on_host(halo->global_ids());
  const auto keys = mirror_on_host(bonded_joint_keys_);
  std::vector<std::uint64_t> global(keys.extent(0));  // still sorted: ids ascend with local rows
  for (std::size_t k = 0; k < global.size(); ++k)
    global[k] = pair_key(id(static_cast<int>(keys(k) >> 32)), id(static_cast<int>(keys(k) & 0xffffffffu)));
  bonded_joint_keys_ = device_copy("bonded_joint_keys", global);
}

template <int Dim>
Kokkos::View<std::uint64_t*> Recorder<Dim>::bonded_joint_keys_now() const {
  const HaloHook<Dim>* halo = sim_.halo();
  if (!halo) return bonded_joint_keys_;
  const auto id = mirror_on_host(halo->global_ids());
  const int* ids = id.data();
  const int n = static_cast<int>(id.extent(0));
  auto local = [&](std::uint64_t global) {  // -1: not on this rank now
    const int g = static_cast<int>(global);
    const int* at = std::lower_bound(ids, ids + n, g);
    return at != ids + n && *at == g ? static_cast<int>(at - ids) : -1;
  };
  const auto keys = mirror_on_host(bonded_joint_keys_);
  std::vector<std::uint64_t> now;
  for (std::size_t k = 0; k < keys.extent(0); ++k) {
    const int a = local(keys(k) >> 32), b = local(keys(k) & 0xffffffffu);
    if (a >= 0 && b >= 0) now.push_back(pair_key(a, b));
  }
  return device_copy("bonded_joint_keys_now", now);
}

template <int Dim>
std::vector<double> Recorder<Dim>::whole_model(const std::vector<double>& field) const {
  HaloHook<Dim>* halo = sim_.halo();
  if (!halo) return field;
  const std::size_t width = field.size() / static_cast<std::size_t>(sim_.particles().count);
  std::vector<double> mine;
  for (int i : halo->owned_rows()) mine.insert(mine.end(), field.begin() + i * width, field.begin() + (i + 1) * width);
  return halo->gather(mine, false);
}

template <int Dim>
void Recorder<Dim>::write_frame() {
  const ProfilingRegion region(kOutputRegion);
  auto host = [](auto view) {
    auto h = Kokkos::create_mirror_view(view);
    copy_to_host(h, view);
    return std::vector<double>(h.data(), h.data() + h.size());
  };
  const auto& p = sim_.particles();
  drain_cracks();  // a frame shows the cracks formed up to it (io/xdmf.hpp)
  std::vector<double> damage(p.count, 0.0);
  if (scene_.flat_joint.enabled) {
    Kokkos::View<int*> installed = installed_bonds_;
    if (const HaloHook<Dim>* halo = sim_.halo()) {  // the owned rows' counts, in this numbering
      const std::vector<int>& owned = halo->owned_rows();
      installed = Kokkos::View<int*>("installed_bonds", p.count);
      copy_rows(installed_bonds_, first_rows(owned.size()), installed, owned);
    }
    damage = host(particle_damage<Dim>(sim_.contacts(), sim_.joints(), installed));
  }
  const std::uint64_t joints = write_joint_rows();
  // The frame's fields by name from the particles' one field list; damage is derived.
  std::vector<std::vector<double>> fields;
  for (const auto& field : frame_fields<Dim>()) {
    if (field.name == "damage") {
      fields.push_back(whole_model(damage));
      continue;
    }
    Particles<Dim>::visit_fields(p, [&](const char* name, const auto& view) {
      if (field.name == name) fields.push_back(whole_model(host(view)));
    });
  }
  if (!out_) return;  // another rank writes
  out_->append_row("frame_rows", {static_cast<double>(sim_.step_count()), static_cast<double>(out_->rows("cracks")),
                                  static_cast<double>(out_->rows("ae_events"))});
  out_->append_frame(sim_.step_count(), sim_.time(), fields);
  xdmf_->add_frame(*out_, sim_.step_count(), sim_.time(), joints);
  if (fabric_) {
    const RoseHistogram rose = fabric_->rose(p, sim_.contacts(), sim_.joints());
    for (const auto& row : fabric_rose_rows(rose, sim_.step_count(), sim_.time())) out_->append_row("fabric_rose", row);
  }
}

template <int Dim>
std::uint64_t Recorder<Dim>::write_joint_rows() {
  if (!scene_.flat_joint.enabled) return 0;
  const JointRows rows = joint_rows<Dim>(sim_.contacts(), sim_.joints(), bonded_joint_keys_now());
  if (HaloHook<Dim>* halo = sim_.halo()) {
    // The joints of the owned first particles, in global ids, rank after rank: the single
    // process's contact order.
    constexpr int kRow = 6;
    const auto pairs = mirror_on_host(rows.pairs);
    const auto state = mirror_on_host(rows.state);
    const auto bonded = mirror_on_host(rows.bonded);
    const auto normal = mirror_on_host(rows.normal_force), shear = mirror_on_host(rows.shear_force);
    const auto id = mirror_on_host(halo->global_ids());
    const auto ghost = mirror_on_host(halo->ghosts());
    std::vector<double> mine;
    for (int s = 0; s < rows.count; ++s)
      if (!ghost(pairs(s, 0)))
        mine.insert(mine.end(), {static_cast<double>(id(pairs(s, 0))), static_cast<double>(id(pairs(s, 1))),
                                 static_cast<double>(state(s)), static_cast<double>(bonded(s)), normal(s), shear(s)});
    const std::vector<double> all = halo->gather(mine, false);
    if (!out_) return 0;
    const std::size_t count = all.size() / kRow;
    RowValues pair_values, state_values, bonded_values, normal_values, shear_values;
    for (std::size_t r = 0; r < count; ++r) {
      const double* v = &all[r * kRow];
      pair_values.integer.insert(pair_values.integer.end(), {static_cast<std::int64_t>(v[0]), static_cast<std::int64_t>(v[1])});
      state_values.integer.push_back(static_cast<std::int64_t>(v[2]));
      bonded_values.integer.push_back(static_cast<std::int64_t>(v[3]));
      normal_values.real.push_back(v[4]);
      shear_values.real.push_back(v[5]);
    }
    out_->append_frame_rows("joint_frames", count, {pair_values, state_values, bonded_values, normal_values, shear_values});
    return count;
  }
  auto integers = [](auto view) {
    auto h = mirror_on_host(view);
    return RowValues{{}, std::vector<std::int64_t>(h.data(), h.data() + h.size())};
  };
  auto reals = [](auto view) {
    auto h = mirror_on_host(view);
    return RowValues{std::vector<double>(h.data(), h.data() + h.size()), {}};
  };
  out_->append_frame_rows("joint_frames", rows.count,
                          {integers(rows.pairs), integers(rows.state), integers(rows.bonded), reals(rows.normal_force),
                           reals(rows.shear_force)});
  return static_cast<std::uint64_t>(rows.count);
}

template <int Dim>
void Recorder<Dim>::drain_cracks() {
  std::vector<Crack> cracks = sim_.drain_cracks();
  if (HaloHook<Dim>* halo = sim_.halo()) cracks = gathered_cracks(*halo, cracks);
  for (const Crack& c : cracks) {
    (c.type == kTensionCrack ? summary_.tension_cracks : summary_.shear_cracks)++;
    if (out_) out_->append_row("cracks", {static_cast<double>(c.step), c.time, static_cast<double>(c.type), c.position[0],
                               c.position[1], c.position[2], static_cast<double>(c.first),
                               static_cast<double>(c.second), static_cast<double>(c.element)});
  }
}

template <int Dim>
double Recorder<Dim>::sample(const SpecimenMeasure& m, const EnergyBalance& e, double axial_strain,
                             double lateral_strain, double volumetric_strain) {
  if (scene_.flat_joint.enabled) summary_.bonds_intact = sim_.joint_counts().bonded_elements;
  const double work_scale = std::max({std::fabs(e.wall_work), e.stored(), 1e-300});
  const double unbalanced = sim_.unbalanced_force_ratio();
  const double coordination = sim_.coordination();
  ++rows_;
  if (out_) out_->append_row("time_series",
                   {static_cast<double>(sim_.step_count()), sim_.time(), axial_strain, lateral_strain,
                    volumetric_strain, m.axial_stress, m.lateral_stress, m.axial_stress - m.lateral_stress,
                    static_cast<double>(summary_.bonds_intact), static_cast<double>(summary_.tension_cracks),
                    static_cast<double>(summary_.shear_cracks), e.kinetic, e.elastic, e.slip_and_viscous, e.damping,
                    e.bond_breakage, e.wall_work, e.error() / work_scale, unbalanced,
                    coordination, platen_speed(sim_.walls())});
  if (out_ && rows_ % 50 == 0) out_->flush();
  if (fabric_ && rows_ % scene_.fabric.interval == 0) write_fabric_row(axial_strain);
  if (ae_) {
    if (loading_stage_) ae_->strain().add(sim_.step_count(), axial_strain);
    record_acoustic_emission(false);
  }
  return unbalanced;
}

template <int Dim>
void Recorder<Dim>::begin_loading() {
  loading_stage_ = true;
  if (ae_) ae_->strain().add(sim_.step_count(), 0.0);  // axial strain counts from here
  if (fabric_) write_fabric_row(0.0);  // the start of loading: the strain is counted from here
}

// Stage bounds also as steps and times (the first loading sample at or past each strain bound),
// for per-stage statistics.
template <int Dim>
void Recorder<Dim>::write_curve_analysis(const std::vector<long>& steps, const std::vector<double>& times,
                                         const std::vector<CurvePoint>& curve, long start_step, double start_time,
                                         double confining_stress) {
  if (!out_) return;  // another rank writes
  const auto& c = summary_.curve;
  out_->append_row("curve_analysis",
                   {static_cast<double>(start_step), start_time, confining_stress, summary_.peak_stress, c.peak,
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

template <int Dim>
void Recorder<Dim>::write_fabric_row(double axial_strain) {
  const auto sums = fabric_->sums(sim_.particles(), sim_.contacts(), sim_.joints());
  std::array<FabricMeasures, kFabricClasses> classes;
  for (int c = 0; c < kFabricClasses; ++c) classes[c] = fabric_measures(sums[c], Dim, fabric_->loading_axis());
  out_->append_row("fabric", fabric_row(Dim, sim_.step_count(), sim_.time(), axial_strain, classes));
  last_fabric_step_ = sim_.step_count();
  if (loading_stage_) fabric_trace_.push_back(fabric_point(axial_strain, classes));
}

// The first and last rows of the loading stage and the row nearest the peak.
template <int Dim>
void Recorder<Dim>::summarise_fabric(double axial_strain, double strain_at_peak) {
  if (!fabric_) return;
  if (sim_.step_count() != last_fabric_step_) write_fabric_row(axial_strain);
  auto& f = summary_.fabric;
  f.enabled = true;
  f.start = fabric_trace_.front();
  f.end = fabric_trace_.back();
  f.peak = *std::min_element(fabric_trace_.begin(), fabric_trace_.end(), [&](const FabricPoint& a, const FabricPoint& b) {
    return std::fabs(a.axial_strain - strain_at_peak) < std::fabs(b.axial_strain - strain_at_peak);
  });
}

template <int Dim>
void Recorder<Dim>::record_acoustic_emission(bool all) {
  const ProfilingRegion region(kAeRegion);
  for (const auto& row : ae_->add(sim_.drain_ae_events(all))) out_->append_row("ae_events", row);
}

template <int Dim>
void Recorder<Dim>::finish_acoustic_emission() {
  record_acoustic_emission(true);
  out_->overwrite_column("ae_events", "damage_stage", ae_->assign_stages(summary_.curve));
  const auto& params = scene_.acoustic_emission;
  AeStatistics& s = summary_.acoustic_emission;
  s = analyse_catalogue(ae_->events(), params.magnitude_bin, params.window_events);
  s.peak_held = sim_.ae_peak_events_held();
  // Into the file, so that `fjdem report` shows these numbers rather than its own.
  for (const auto& bin : s.magnitudes) out_->append_row("ae_magnitudes", magnitude_row(bin));
  for (const auto& e : b_value_estimates(s)) out_->append_row("ae_b_values", b_value_row(e));
  for (const auto& w : s.windows) out_->append_row("ae_b_windows", b_window_row(w));
}

template <int Dim>
void Recorder<Dim>::finish() {
  drain_cracks();
  if (ae_) finish_acoustic_emission();
  write_frame();
}

template <int Dim>
void Recorder<Dim>::write_checkpoint(const std::function<void(StateWriter&)>& save_laboratory) {
  const ProfilingRegion region(kOutputRegion);
  const auto begin = std::chrono::steady_clock::now();
  HaloHook<Dim>* halo = sim_.halo();
  // With a halo: every rank's state and the global ids of its particles. The ranks r > 0 write
  // theirs first; rank 0's file, which names the step, only once they all have.
  auto save_rank = [&](StateWriter& w) {
    {
      auto g = w.group("halo");
      w.value("ranks", halo->ranks());
      const auto id = mirror_on_host(halo->global_ids());
      w.vector("ids", std::vector<int>(id.data(), id.data() + id.extent(0)));
    }
    {
      auto g = w.group("simulation");
      sim_.save_state(w);
    }
    auto g = w.group("laboratory");
    save_laboratory(w);
  };
  if (halo) {
    drain_cracks();  // the time loop's state holds no cracks a rebuild took and not yet recorded
    const std::string mine = rank_checkpoint_path(checkpoints_.path, sim_.step_count(), halo->rank());
    if (halo->rank() > 0) {
      CheckpointWriter w(mine);
      save_rank(w);
      w.commit();
      last_checkpoint_bytes_ = w.bytes();
    }
    halo->max_over_ranks(0.0);  // every rank file is in place
    if (halo->rank() > 0) {
      halo->max_over_ranks(0.0);  // and rank 0's file names them
      if (!last_rank_checkpoint_.empty() && last_rank_checkpoint_ != mine) std::remove(last_rank_checkpoint_.c_str());
      last_rank_checkpoint_ = mine;
      checkpoints_.last_step = sim_.step_count();
      checkpoints_.last_path = checkpoints_.path;
      checkpoints_.last_time = std::chrono::steady_clock::now();
      last_checkpoint_seconds_ = std::chrono::duration<double>(checkpoints_.last_time - begin).count();
      return;
    }
  }
  const auto sizes = out_->dataset_sizes();  // writes the rows so far: the file holds what is counted
  // The output as counted, for a restart to put back: first, so that a kill before the checkpoint
  // is renamed leaves a copy holding at least what the older checkpoint counts.
  durable_copy(out_->path(), output_copy_path(checkpoints_.path));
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
  if (halo) {
    save_rank(w);
  } else {
    {
      auto g = w.group("simulation");
      sim_.save_state(w);
    }
    auto g = w.group("laboratory");
    save_laboratory(w);
  }
  w.commit();
  if (halo) halo->max_over_ranks(0.0);  // the other ranks may now remove their older files
  checkpoints_.last_step = sim_.step_count();
  checkpoints_.last_path = checkpoints_.path;
  checkpoints_.last_time = std::chrono::steady_clock::now();
  last_checkpoint_bytes_ = w.bytes();
  last_checkpoint_seconds_ = std::chrono::duration<double>(checkpoints_.last_time - begin).count();
}

template <int Dim>
void Recorder<Dim>::resumed_from(const std::string& path) {
  checkpoints_.last_step = sim_.step_count();
  checkpoints_.last_path = path;
  if (sim_.halo() && sim_.halo()->rank() > 0) {  // its own file; rank 0's names the checkpoint
    last_rank_checkpoint_ = path;
    checkpoints_.last_path = checkpoints_.path;
  }
}

// After a checkpoint, with the output flushed.
template <int Dim>
void Recorder<Dim>::stop(int signal_number, const std::string& stage) {
  if (out_) out_->flush();
  std::string message = std::string("stopped by ") + signal_name(signal_number) + " at step " +
                        std::to_string(sim_.step_count()) + " (" + stage + "); the output \"" + summary_.output_file +
                        "\" holds everything up to here; ";
  char size[96];
  std::snprintf(size, sizeof size, " (%.3g MB, written in %.3g s)", last_checkpoint_bytes_ / 1e6,
                last_checkpoint_seconds_);
  message += "checkpoint \"" + checkpoints_.path + "\"" + size + "; go on with: fjdem run " + checkpoints_.scene_path +
             " --restart " + checkpoints_.path + (scene_.overrides.empty() ? "" : " and the same --set overrides") +
             (sim_.halo() ? " under mpirun -np " + std::to_string(sim_.halo()->ranks()) : "");
  throw Interrupted(message, signal_number);
}

template <int Dim>
std::string Recorder<Dim>::files_after_fault() const {
  if (!out_ && sim_.halo()) return "";  // rank 0 names the files
  std::string text = "; the output \"" + (out_ ? out_->path() : std::string()) + "\" holds the run up to its last flush";
  if (checkpoints_.last_step >= 0)
    text += "; the last checkpoint, \"" + checkpoints_.last_path + "\", is of step " + std::to_string(checkpoints_.last_step);
  return text;
}

template <int Dim>
void Recorder<Dim>::save_state(StateWriter& w) const {
  w.records("fabric_trace", fabric_trace_);
  if (sim_.halo() && scene_.flat_joint.enabled) {
    // A restart's ghosts are those of the checkpoint, not of the installation: what the frames
    // measure damage against comes from here.
    w.view("installed_bonds", installed_bonds_);
    w.view("bonded_joint_keys", bonded_joint_keys_);
  }
  if (ae_) {
    auto g = w.group("acoustic_emission");
    ae_->save_checkpoint(w);
  }
}

template <int Dim>
void Recorder<Dim>::load_state(StateReader& r) {
  fabric_trace_ = r.records<FabricPoint>("fabric_trace");
  if (sim_.halo() && scene_.flat_joint.enabled) {
    installed_bonds_ = r.view<Kokkos::View<int*>>("installed_bonds", "installed_bonds");
    bonded_joint_keys_ = r.view<Kokkos::View<std::uint64_t*>>("bonded_joint_keys", "bonded_joint_keys");
  }
  if (ae_) {
    auto g = r.group("acoustic_emission");
    ae_->load_checkpoint(r);
  }
}

template class Recorder<2>;
template class Recorder<3>;

}  // namespace fjdem
