// The time loop (core/simulation.hpp): construction, the step, force evaluation and its device
// tallies, time-step updates. The step report and the fault checks: core/simulation_checks.cpp;
// queries: core/simulation_queries.cpp; checkpoints: core/simulation_state.cpp.
#include "core/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "core/errors.hpp"
#include "core/profiling.hpp"
#include "core/transfer.hpp"
#include "kernels/integrate.hpp"
#include "kernels/time_step.hpp"

namespace fjdem {

template <int Dim>
Simulation<Dim>::Simulation(Particles<Dim> particles, WallSet<Dim> walls, const SimulationConfig& config,
                            std::shared_ptr<HaloHook<Dim>> halo)
    : particles_(particles), walls_(walls), config_(config), neighbors_(0.0, 0.0), halo_(std::move(halo)) {
  const int n = particles_.count;
  if (n < 1) throw InputError("a simulation needs at least one particle");
  // AE events are not merged over ranks yet (their sources would be a rank's cracks alone).
  if (halo_ && (config_.skin <= 0.0 || config_.acoustic_emission))
    throw InputError("a simulation over several processes needs an explicit skin, and no acoustic emission yet");
  if (walls_.count > kMaxWalls) throw InputError("at most " + std::to_string(kMaxWalls) + " walls");
  double skin = config_.skin;
  if (skin <= 0.0) skin = kDefaultSkinRadii * mean_radius(particles_);
  neighbors_ = NeighborSearch<Dim>(skin, config_.range);
  wall_shear_ = Kokkos::View<double***>("wall_shear", n, kMaxWalls, Dim);
  wall_partials_.value = Kokkos::View<double***>("wall_partial", n, kMaxWalls, WallColumn<Dim>::kCount);
  wall_partials_.active = Kokkos::View<unsigned char**>("wall_partial_active", n, kMaxWalls);
  wall_block_sums_ = Kokkos::View<double***>("wall_block_sums", (n + kWallBlock - 1) / kWallBlock, kMaxWalls,
                                             WallColumn<Dim>::kCount);
  tallies_.wall_sums = Kokkos::View<double*>("wall_sums", kMaxWalls * WallColumn<Dim>::kCount);
  tallies_.previous_wall_sums = Kokkos::View<double*>("previous_wall_sums", kMaxWalls * WallColumn<Dim>::kCount);
  if (config_.flat_joints) cracks_ = CrackBuffer<Dim>(config_.crack_capacity);
  if (config_.acoustic_emission) {
    if (!config_.flat_joints) throw InputError("acoustic emission needs flat joints (its sources are joint cracks)");
    ae_.emplace(config_.ae, config_.crack_capacity);
  }
  neighbors_.build(particles_, contacts_);
  after_rebuild(0);
  update_time_step();
  evaluate_forces(0.0);  // forces at t = 0; no shear increment
  const EnergyBalance e = energy();  // with a halo: the whole model's
  energy_.initial = e.kinetic + e.elastic;
}

template <int Dim>
void Simulation<Dim>::after_rebuild(int joints_before) {
  check_state();  // first: a NaN or escaped particle also loses its contacts, which would mislead
  if (!contact_origin_.empty()) {
    // The rebuild matched against the renumbered old list: point previous_index at the old rows.
    auto previous = mirror_on_host(contacts_.previous_index);
    for (int c = 0; c < contacts_.count; ++c)
      if (previous(c) >= 0) previous(c) = contact_origin_[previous(c)];
    copy_to_device(contacts_.previous_index, previous);
    contact_origin_.clear();
  }
  remap_contact_history(contacts_);
  if (config_.flat_joints) {
    const int before = joints_before;
    if (joints_.is_joint.extent(0) == 0)
      joints_ = allocate_flat_joints<Dim>(contacts_.count, config_.joint_law.element_count(Dim));
    else
      remap_flat_joints(joints_, contacts_.previous_index);
    const int after = counted_joints();
    if (after < before)
      throw RuntimeError(std::to_string(before - after) + " flat joint(s) left the neighbour list at step " +
                         std::to_string(step_) + ": particles moved apart faster than the skin allows");
  }
}


namespace {
// A counter-based random number in [0, 1) for a pair: the same on every backend and order.
KOKKOS_INLINE_FUNCTION double pair_uniform(std::uint64_t seed, int a, int b) {
  std::uint64_t z = seed ^ ((static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b));
  z += 0x9e3779b97f4a7c15ULL;  // splitmix64
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53;
}
}  // namespace

template <int Dim>
JointCounts Simulation<Dim>::install_flat_joints(const JointInstallation& how) {
  if (!config_.flat_joints) throw InputError("flat joints are not enabled in this simulation");
  const double elastic_before = energy().elastic;
  auto j = joints_;
  auto first = contacts_.first; auto second = contacts_.second; auto shear = contacts_.shear_force;
  auto x = particles_.x; auto radius = particles_.radius;
  const int elements = config_.joint_law.element_count(Dim);
  const bool global = halo_ != nullptr;
  const Kokkos::View<int*> id = global ? halo_->global_ids() : Kokkos::View<int*>();
  Kokkos::parallel_for("install_flat_joints", contacts_.count, KOKKOS_LAMBDA(int c) {
    const int a = first(c), b = second(c);
    const double gap = norm(load<Dim>(x, b) - load<Dim>(x, a)) - radius(a) - radius(b);
    if (gap >= how.installation_gap) return;
    j.is_joint(c) = 1;
    // Keyed by global ids: the same draw whatever part of the model this process holds.
    const int ga = global ? id(a) : a, gb = global ? id(b) : b;
    const bool joint_bonded = pair_uniform(how.seed, ga, gb) < how.bonded_fraction;
    for (int e = 0; e < elements; ++e) {
      // Each element its own fixed draw: raising phi_B only adds bonds, as per joint.
      const bool bonded = how.per_element ? pair_uniform(how.seed + 0x9e3779b97f4a7c15ULL * (e + 1), ga, gb) < how.bonded_fraction
                                          : joint_bonded;
      j.state(c, e) = bonded ? kBonded : kUnbonded;
      // Notional surfaces made parallel: no force at installation (gapped elements open by g0).
      j.gap(c, e) = bonded || how.slit ? 0.0 : how.initial_gap;
      j.normal_force(c, e) = 0.0;
      for (int k = 0; k < Dim - 1; ++k) j.shear_force(c, e * (Dim - 1) + k) = 0.0;
    }
    for (int k = 0; k < static_cast<int>(j.frame.extent(1)); ++k) j.frame(c, k) = 0.0;  // chosen at first use
    for (int k = 0; k < Dim; ++k) shear(c, k) = 0.0;
  });
  evaluate_forces(0.0);
  // Joints are installed stress-free, so the energy the replaced contacts held leaves the model
  // here by definition, not through a loss: the balance starts again from the installed state.
  energy_.initial += energy().elastic - elastic_before;
  update_time_step();
  return joint_counts();
}

template <int Dim>
std::vector<Crack> Simulation<Dim>::drain_cracks() {
  settle_checks();
  std::vector<Crack> out = std::move(pending_cracks_);
  pending_cracks_.clear();
  if (!config_.flat_joints) return out;
  const bool taken = take_cracks(out);
  // Within a step the order of atomic slots is free; sorting makes the record deterministic.
  std::sort(out.begin(), out.end(), [](const Crack& a, const Crack& b) {
    return std::tie(a.step, a.first, a.second, a.element) < std::tie(b.step, b.first, b.second, b.element);
  });
  if (taken && ae_) ae_->crack_buffer_cleared();
  return out;
}

template <int Dim>
bool Simulation<Dim>::take_cracks(std::vector<Crack>& out) {
  int count = 0;
  copy_to_host(count, cracks_.count);
  if (count == 0) return false;
  if (count > cracks_.capacity)
    throw RuntimeError(std::to_string(count) + " cracks between two drains exceed the crack buffer (" +
                       std::to_string(cracks_.capacity) + "): sample more often (output.sample_interval)");
  auto step = mirror_on_host(cracks_.step);
  auto time = mirror_on_host(cracks_.time);
  auto type = mirror_on_host(cracks_.type);
  auto position = mirror_on_host(cracks_.position);
  auto where = mirror_on_host(cracks_.where);
  Kokkos::View<int*>::HostMirror id;
  Kokkos::View<unsigned char*>::HostMirror ghost;
  if (halo_) {
    id = mirror_on_host(halo_->global_ids());
    ghost = mirror_on_host(halo_->ghosts());
  }
  for (int k = 0; k < count; ++k) {
    Crack c;
    c.step = step(k);
    c.time = time(k);
    c.type = type(k);
    for (int d = 0; d < 3; ++d) c.position[d] = d < Dim ? position(k, d) : 0.0;
    c.first = where(k, 0);
    c.second = where(k, 1);
    c.element = where(k, 2);
    if (halo_) {
      // The owner of the pair's first (lower-id) particle records it; the other copy does not.
      if (ghost(c.first)) continue;
      c.first = id(c.first);
      c.second = id(c.second);
    }
    out.push_back(c);
  }
  Kokkos::deep_copy(cracks_.count, 0);
  return true;
}

template <int Dim>
int Simulation<Dim>::counted_joints() const {
  if (!halo_) return joint_counts().joints;
  if (!config_.flat_joints || joints_.is_joint.extent(0) == 0) return 0;
  auto is_joint = joints_.is_joint;
  auto first = contacts_.first;
  auto ghost = halo_->ghosts();
  int joints = 0;
  reduce_to_host("owned_joints", static_cast<int>(is_joint.extent(0)), KOKKOS_LAMBDA(int c, int& j) {
    if (is_joint(c) && !ghost(first(c))) ++j;
  }, joints);
  return joints;
}

template <int Dim>
void Simulation<Dim>::adopt_particles(typename HaloHook<Dim>::Regathered regathered) {
  const std::vector<int>& from_old = regathered.from_old;
  const int n = regathered.particles.count, old_n = particles_.count;
  std::vector<int> to_new(old_n, -1);
  for (int r = 0; r < n; ++r)
    if (from_old[r] >= 0) to_new[from_old[r]] = r;

  // The old contact list in the new numbering (its pairs with a particle that left dropped):
  // rows by the new first particle, each still sorted by second, since both numberings ascend
  // with the global id. The rebuild matches the new list against it.
  {
    const auto row_start = mirror_on_host(contacts_.row_start);
    const auto second = mirror_on_host(contacts_.second);
    std::vector<int> start(n + 1, 0), seconds;
    contact_origin_.clear();
    for (int r = 0; r < n; ++r) {
      const int i = from_old[r];
      if (i >= 0)
        for (int c = row_start(i); c < row_start(i + 1); ++c)
          if (to_new[second(c)] >= 0) {
            seconds.push_back(to_new[second(c)]);
            contact_origin_.push_back(c);
          }
      start[r + 1] = static_cast<int>(seconds.size());
    }
    Kokkos::View<int*> new_start("row_start", n + 1), new_second("second", seconds.size());
    auto hs = Kokkos::create_mirror_view(new_start);
    auto h2 = Kokkos::create_mirror_view(new_second);
    for (int r = 0; r <= n; ++r) hs(r) = start[r];
    for (std::size_t c = 0; c < seconds.size(); ++c) h2(c) = seconds[c];
    copy_to_device(new_start, hs);
    copy_to_device(new_second, h2);
    contacts_.row_start = new_start;
    contacts_.second = new_second;
  }

  // Per-particle wall state, row by row (arrivals: no wall history).
  {
    std::vector<int> kept, kept_from;
    for (int r = 0; r < n; ++r)
      if (from_old[r] >= 0) {
        kept.push_back(r);
        kept_from.push_back(from_old[r]);
      }
    Kokkos::View<double***> shear("wall_shear", n, kMaxWalls, Dim);
    WallPartials partials;
    partials.value = Kokkos::View<double***>("wall_partial", n, kMaxWalls, WallColumn<Dim>::kCount);
    partials.active = Kokkos::View<unsigned char**>("wall_partial_active", n, kMaxWalls);
    copy_rows(wall_shear_, kept_from, shear, kept);
    copy_rows(wall_partials_.value, kept_from, partials.value, kept);
    copy_rows(wall_partials_.active, kept_from, partials.active, kept);
    wall_shear_ = shear;
    wall_partials_ = partials;
    wall_block_sums_ = Kokkos::View<double***>("wall_block_sums", (n + kWallBlock - 1) / kWallBlock, kMaxWalls,
                                               WallColumn<Dim>::kCount);
  }
  particles_ = regathered.particles;
}

template <int Dim>
std::vector<AeEventRecord> Simulation<Dim>::drain_ae_events(bool all) {
  if (!ae_) return {};
  return ae_->drain(all);
}

template <int Dim>
void Simulation<Dim>::update_time_step() {
  critical_dt_ = critical_time_step(particles_, contacts_, walls_, config_.law, neighbors_.range() + neighbors_.skin());
  if (membrane_)
    critical_dt_ = std::min(critical_dt_, membrane_->particle_critical_time_step(particles_, contacts_, walls_, config_.law,
                                                                                neighbors_.range() + neighbors_.skin()));
  if (halo_) critical_dt_ = halo_->min_over_ranks(critical_dt_);
  if (config_.fixed_dt > 0.0) {
    dt_ = config_.fixed_dt;
    if (dt_ > critical_dt_ && !config_.force_dt) {
      std::ostringstream msg;
      msg << "time.dt = " << dt_ << " s is above the critical time step " << critical_dt_
          << " s (step " << step_ << "); use a smaller dt, time.dt = 0 (automatic) or time.force_dt = true";
      if (step_ == 0) throw InputError(msg.str());
      throw RuntimeError(msg.str());
    }
  } else {
    dt_ = config_.safety * critical_dt_;
  }
  if (membrane_) membrane_->set_time_step(dt_, config_.law);
}

template <int Dim>
void Simulation<Dim>::attach_membrane(std::shared_ptr<MembraneHook<Dim>> membrane) {
  if (walls_.count >= kMaxWalls)
    throw InputError("a membrane needs a free wall slot: at most " + std::to_string(kMaxWalls - 1) + " walls with it");
  membrane_ = std::move(membrane);
  membrane_->attach(particles_, neighbors_.skin());
  update_time_step();
  evaluate_forces(0.0);
  energy_.initial += membrane_load().elastic;  // the membrane's contacts at the start
}


template <int Dim>
void Simulation<Dim>::evaluate_forces(double dt) {
  if (config_.flat_joints) {
    compute_contacts_with_joints(particles_, contacts_, joints_, cracks_, config_.joint_law, config_.law, dt,
                                 step_ + (dt > 0.0 ? 1 : 0), time_ + dt, tallies_.joint_lost, ghosts());
    joint_energies_current_ = false;
  } else {
    compute_linear_contacts(particles_, contacts_, config_.law, dt, tallies_.linear_lost, ghosts());
  }
  Vec<Dim> gravity;
  for (int k = 0; k < Dim; ++k) gravity[k] = config_.gravity[k];
  gather_contact_forces(particles_, contacts_, gravity);
  // The membrane's sums take the slot after the walls and are reduced with theirs.
  const int slots = wall_slots();
  std::swap(tallies_.wall_sums, tallies_.previous_wall_sums);
  if (slots > 0) {
    if (walls_.count > 0) add_wall_forces(particles_, walls_, config_.law, dt, wall_shear_, wall_partials_);
    if (membrane_) {
      const ProfilingRegion region(kMembraneRegion);
      membrane_->add_forces(particles_, config_.law, dt, wall_partials_, walls_.count);
    }
    if (halo_) sum_walls_over_ranks(slots);
    else sum_wall_partials(wall_partials_, wall_block_sums_, particles_.count, slots, tallies_.wall_sums);
  }
  tally_forces(slots);
  loads_on_host_ = false;
  energy_on_host_ = false;
  if (ae_) {  // the one copy a step with acoustic emission adds (AE needs flat joints)
    DissipationSums lost;
    copy_to_host(lost, tallies_.joint_lost);
    cracks_since_ae_ |= lost.v[kCracksFormed] > 0.0;
  }
}

template <int Dim>
void Simulation<Dim>::sum_walls_over_ranks(int slots) {
  auto sums = Kokkos::create_mirror_view(tallies_.wall_sums);
  halo_->sum_walls(wall_partials_, slots, sums.data());
  copy_to_device(tallies_.wall_sums, sums);
}

// The losses of one force evaluation onto the cumulative tallies, in the order the host used to
// add them: the contacts' loss, then each wall slot's.
template <int Dim>
void Simulation<Dim>::tally_forces(int slots) {
  using T = StepTallies;
  using Col = WallColumn<Dim>;
  auto energy = tallies_.energy; auto joint_lost = tallies_.joint_lost; auto linear_lost = tallies_.linear_lost;
  auto sums = tallies_.wall_sums;
  const bool joints = config_.flat_joints;
  Kokkos::parallel_for("energy_tally_forces", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    if (joints) {
      energy(T::kSlipAndViscous) += joint_lost().v[kSlipLoss];
      energy(T::kBondBreakage) += joint_lost().v[kBreakageLoss];
    } else {
      energy(T::kSlipAndViscous) += linear_lost();
    }
    for (int w = 0; w < slots; ++w) energy(T::kSlipAndViscous) += sums(w * Col::kCount + Col::kDissipated);
  });
}

// The step's damping work and the wall work by the trapezoid rule: the power of the forces at the
// start of the step (the evaluation before) and at its end, with the velocity the wall moved at
// during it (a servo may have changed the velocity since the forces before were evaluated). On a
// cylinder the force along each particle's radius is minus its normal component.
template <int Dim>
void Simulation<Dim>::tally_step(double dt) {
  using T = StepTallies;
  using Col = WallColumn<Dim>;
  auto energy = tallies_.energy; auto kick0 = tallies_.kick_work[0]; auto kick1 = tallies_.kick_work[1];
  auto before = tallies_.previous_wall_sums; auto after = tallies_.wall_sums;
  const WallSet<Dim> walls = walls_;
  const bool membrane = membrane_ != nullptr;
  Kokkos::parallel_for("energy_tally_step", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    for (int w = 0; w < walls.count; ++w) {
      const Wall<Dim>& wall = walls.wall[w];
      Vec<Dim> force;
      for (int k = 0; k < Dim; ++k) force[k] = before(w * Col::kCount + Col::kForce + k);
      const double power_before =
          dot(force, wall.velocity) -
          (wall.kind == kCylinderWall ? wall.radial_velocity * before(w * Col::kCount + Col::kNormalForce) : 0.0);
      energy(T::kWallWork) += 0.5 * (power_before + after(w * Col::kCount + Col::kPower)) * dt;
    }
    if (membrane) {
      const int m = walls.count * Col::kCount + Col::kPower;
      energy(T::kWallWork) += 0.5 * (before(m) + after(m)) * dt;
    }
    energy(T::kDamping) -= kick0();
    energy(T::kDamping) -= kick1();
  });
}

template <int Dim>
void Simulation<Dim>::refresh_joint_energies() const {
  if (joint_energies_current_) return;
  store_joint_energies(particles_, contacts_, joints_, config_.joint_law);
  joint_energies_current_ = true;
}

template <int Dim>
void Simulation<Dim>::sync_energy() const {
  settle_checks();
  if (energy_on_host_) return;
  auto host = Kokkos::create_mirror_view(tallies_.energy);
  copy_to_host(host, tallies_.energy);
  StepTallies::into_balance(host.data(), energy_);
  energy_on_host_ = true;
}

template <int Dim>
void Simulation<Dim>::sync_loads() const {
  settle_checks();
  if (loads_on_host_) return;
  auto sums = Kokkos::create_mirror_view(tallies_.wall_sums);
  if (wall_slots() > 0) copy_to_host(sums, tallies_.wall_sums);
  loads_from(sums.data());
}

// The wall sums (slot * WallColumn::kCount + column) as the walls' and the membrane's loads.
template <int Dim>
void Simulation<Dim>::loads_from(const double* sums) const {
  using Col = WallColumn<Dim>;
  wall_loads_.assign(walls_.count, WallLoad<Dim>{});
  for (int w = 0; w < wall_slots(); ++w) {
    const double* row = &sums[w * Col::kCount];
    auto& load = w < walls_.count ? wall_loads_[w] : membrane_load_;
    for (int k = 0; k < Dim; ++k) load.force[k] = row[Col::kForce + k];
    load.normal_force = row[Col::kNormalForce];
    load.stiffness = row[Col::kStiffness];
    load.elastic = row[Col::kElastic];
    load.power = row[Col::kPower];
  }
  loads_on_host_ = true;
}

// The first half kick and the drift, then the step's one copy to the host: the excursion, the
// loads of the last evaluation and the fault check of the step before (read_report).
template <int Dim>
void Simulation<Dim>::begin_step() {
  const double dt = step_dt_ = dt_;
  in_step_ = true;
  half_kick(particles_, dt, config_.local_damping, true, tallies_.kick_work[0], ghosts());
  if (halo_) halo_->exchange(particles_);
  const bool gravity = gravity_on();
  if (gravity) {
    auto v = particles_.v; auto mass = particles_.mass;
    Vec<Dim> g;
    for (int k = 0; k < Dim; ++k) g[k] = config_.gravity[k];
    const auto skip = ghosts();
    const bool skipping = skip.extent(0) > 0;
    Kokkos::parallel_reduce("gravity_power", particles_.count, KOKKOS_LAMBDA(int i, double& s) {
      if (skipping && skip(i)) return;
      for (int k = 0; k < Dim; ++k) s += mass(i) * g[k] * v(i, k);
    }, sums_.gravity_power);
  }
  neighbors_.max_excursion(particles_, sums_.excursion);
  assemble_report(gravity);
  read_report();
  if (gravity) energy_.gravity_work += report_host_.gravity_power * dt;  // x advanced by v dt exactly
  loads_from(report_host_.wall_sums);
}

template <int Dim>
void Simulation<Dim>::finish_step() {
  const double dt = step_dt_;
  for (int w = 0; w < walls_.count; ++w) {
    auto& wall = walls_.wall[w];
    wall.point += dt * wall.velocity;
    wall.radius += dt * wall.radial_velocity;
  }

  const double excursion = halo_ ? halo_->max_over_ranks(report_host_.excursion) : report_host_.excursion;
  const bool rebuilt = neighbors_.needs_build(particles_, excursion);
  if (rebuilt) {
    const int joints_before = counted_joints();
    if (halo_) {
      if (config_.flat_joints) take_cracks(pending_cracks_);  // in the old numbering, before the halo moves on
      adopt_particles(halo_->choose_ghosts(particles_));
    }
    try {
      neighbors_.build(particles_, contacts_);
    } catch (const RuntimeError&) {
      check_state();  // names the particle, where the search can only say that one is lost
      throw;
    }
    after_rebuild(joints_before);
    update_time_step();
  }
  if (membrane_) {
    const ProfilingRegion region(kMembraneRegion);
    membrane_->advance(particles_, walls_, dt, rebuilt);
  }
  evaluate_forces(dt);
  if (ae_) {
    // The cracks of this step are still in the buffer (drains happen between steps).
    ae_->after_forces(particles_, contacts_, cracks_, cracks_since_ae_, step_ + 1, time_ + dt, dt);
    cracks_since_ae_ = false;
  }
  half_kick(particles_, dt, config_.local_damping, false, tallies_.kick_work[1], ghosts());
  tally_step(dt);
  ++step_;
  time_ += dt;
  in_step_ = false;
  if (config_.fault_check_interval > 0 && step_ % config_.fault_check_interval == 0)
    launch_checks(config_.energy_error_limit > 0.0);
}

template <int Dim>
void Simulation<Dim>::run(long steps) {
  for (long s = 0; s < steps; ++s) step();
  settle_checks();
}

template class Simulation<2>;
template class Simulation<3>;

}  // namespace fjdem
