#include "core/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <type_traits>
#include <sstream>

#include "core/state_archive.hpp"
#include "core/errors.hpp"
#include "kernels/integrate.hpp"
#include "kernels/time_step.hpp"
#include "core/profiling.hpp"
#include "core/transfer.hpp"

namespace fjdem {

// A kernel of its own: nvcc does not allow device lambdas in constructors.
template <int Dim>
double mean_particle_radius(const Particles<Dim>& p) {
  auto radius = p.radius;
  double sum = 0.0;
  reduce_to_host("mean_radius", p.count, KOKKOS_LAMBDA(int i, double& s) { s += radius(i); }, sum);
  return sum / p.count;
}

template <int Dim>
Simulation<Dim>::Simulation(Particles<Dim> particles, WallSet<Dim> walls, const SimulationConfig& config)
    : particles_(particles), walls_(walls), config_(config), neighbors_(0.0, 0.0) {
  const int n = particles_.count;
  if (n < 1) throw InputError("a simulation needs at least one particle");
  if (walls_.count > kMaxWalls) throw InputError("at most " + std::to_string(kMaxWalls) + " walls");
  double skin = config_.skin;
  if (skin <= 0.0) skin = 0.2 * mean_particle_radius(particles_);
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
  after_rebuild();
  update_time_step();
  evaluate_forces(0.0);  // forces at t = 0; no shear increment
  energy_.initial = kinetic_energy(particles_) + energy().elastic;
}

template <int Dim>
void Simulation<Dim>::after_rebuild() {
  check_state();  // first: a NaN or escaped particle also loses its contacts, which would mislead
  remap_contact_history(contacts_);
  if (config_.flat_joints) {
    const int before = joint_counts().joints;
    if (joints_.is_joint.extent(0) == 0)
      joints_ = allocate_flat_joints<Dim>(contacts_.count, config_.joint_law.element_count(Dim));
    else
      remap_flat_joints(joints_, contacts_.previous_index);
    const int after = joint_counts().joints;
    if (after < before)
      throw RuntimeError(std::to_string(before - after) + " flat joint(s) left the neighbour list at step " +
                         std::to_string(step_) + ": particles moved apart faster than the skin allows");
  }
}

template <int Dim>
JointCounts Simulation<Dim>::joint_counts() const {
  JointCounts counts;
  if (!config_.flat_joints || joints_.is_joint.extent(0) == 0) return counts;
  auto is_joint = joints_.is_joint;
  auto state = joints_.state;
  const int elements = static_cast<int>(state.extent(1));
  int joints = 0, bonded_joints = 0;
  long bonded = 0;
  const int n = static_cast<int>(is_joint.extent(0));
  reduce_to_host("joint_counts", n, KOKKOS_LAMBDA(int c, int& j, int& bj) {
    if (!is_joint(c)) return;
    ++j;
    for (int e = 0; e < elements; ++e)
      if (state(c, e) == kBonded) { ++bj; break; }
  }, joints, bonded_joints);
  reduce_to_host("bonded_elements", n, KOKKOS_LAMBDA(int c, long& b) {
    if (!is_joint(c)) return;
    for (int e = 0; e < elements; ++e) b += state(c, e) == kBonded;
  }, bonded);
  counts.joints = joints;
  counts.bonded_joints = bonded_joints;
  counts.bonded_elements = bonded;
  return counts;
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
  Kokkos::parallel_for("install_flat_joints", contacts_.count, KOKKOS_LAMBDA(int c) {
    const int a = first(c), b = second(c);
    const double gap = norm(load<Dim>(x, b) - load<Dim>(x, a)) - radius(a) - radius(b);
    if (gap >= how.installation_gap) return;
    j.is_joint(c) = 1;
    const bool joint_bonded = pair_uniform(how.seed, a, b) < how.bonded_fraction;
    for (int e = 0; e < elements; ++e) {
      // Each element its own fixed draw: raising phi_B only adds bonds, as per joint.
      const bool bonded = how.per_element ? pair_uniform(how.seed + 0x9e3779b97f4a7c15ULL * (e + 1), a, b) < how.bonded_fraction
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
  std::vector<Crack> out;
  if (!config_.flat_joints) return out;
  int count = 0;
  copy_to_host(count, cracks_.count);
  if (count == 0) return out;
  if (count > cracks_.capacity)
    throw RuntimeError(std::to_string(count) + " cracks between two drains exceed the crack buffer (" +
                       std::to_string(cracks_.capacity) + "): sample more often (output.sample_interval)");
  auto step = mirror_on_host(cracks_.step);
  auto time = mirror_on_host(cracks_.time);
  auto type = mirror_on_host(cracks_.type);
  auto position = mirror_on_host(cracks_.position);
  auto where = mirror_on_host(cracks_.where);
  out.resize(count);
  for (int k = 0; k < count; ++k) {
    Crack& c = out[k];
    c.step = step(k);
    c.time = time(k);
    c.type = type(k);
    for (int d = 0; d < 3; ++d) c.position[d] = d < Dim ? position(k, d) : 0.0;
    c.first = where(k, 0);
    c.second = where(k, 1);
    c.element = where(k, 2);
  }
  // Within a step the order of atomic slots is free; sorting makes the record deterministic.
  std::sort(out.begin(), out.end(), [](const Crack& a, const Crack& b) {
    return std::tie(a.step, a.first, a.second, a.element) < std::tie(b.step, b.first, b.second, b.element);
  });
  Kokkos::deep_copy(cracks_.count, 0);
  if (ae_) ae_->crack_buffer_cleared();
  return out;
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

namespace {

// What a fault scan checks, per particle in this order; the first failing one is reported.
enum FaultQuantity : int { kFaultX, kFaultV, kFaultOmega, kFaultForce, kFaultMoment, kFaultEscaped };

const char* fault_quantity_name(int q) {
  static const char* names[] = {"position x", "velocity v", "angular velocity omega", "force", "moment"};
  return names[q];
}

template <class HostRow>
std::string components(const HostRow& row, const char* unit) {
  std::ostringstream o;
  o.precision(6);
  o << "(";
  for (size_t k = 0; k < row.extent(0); ++k) o << (k ? ", " : "") << row(k);
  o << ") " << unit;
  return o.str();
}

}  // namespace

template <int Dim>
void Simulation<Dim>::check_state() const {
  bool bounded = false;
  Vec<Dim> lo, hi;  // plain vectors in the kernel (no std::array on a device)
  for (int k = 0; k < Dim; ++k) {
    lo[k] = config_.bounds_lo[k];
    hi[k] = config_.bounds_hi[k];
    bounded |= hi[k] > lo[k];
  }
  auto x = particles_.x; auto v = particles_.v; auto omega = particles_.omega;
  auto force = particles_.force; auto moment = particles_.moment;
  // The smallest quantity * particles + particle that fails: the same report on every backend,
  // and a NaN position (where a NaN force lands one step later) before the NaN forces it spreads.
  const long n = particles_.count;
  long first = 0;
  reduce_to_host("fault_scan", particles_.count, KOKKOS_LAMBDA(int i, long& m) {
    int q = -1;
    for (int k = 0; k < Dim && q < 0; ++k) if (!compat::isfinite(x(i, k))) q = kFaultX;
    for (int k = 0; k < Dim && q < 0; ++k) if (!compat::isfinite(v(i, k))) q = kFaultV;
    for (int k = 0; k < kSpinDim<Dim> && q < 0; ++k) if (!compat::isfinite(omega(i, k))) q = kFaultOmega;
    for (int k = 0; k < Dim && q < 0; ++k) if (!compat::isfinite(force(i, k))) q = kFaultForce;
    for (int k = 0; k < kSpinDim<Dim> && q < 0; ++k) if (!compat::isfinite(moment(i, k))) q = kFaultMoment;
    for (int k = 0; k < Dim && q < 0 && bounded; ++k) if (!(x(i, k) >= lo[k] && x(i, k) <= hi[k])) q = kFaultEscaped;
    if (q >= 0 && q * n + i < m) m = q * n + i;
  }, Kokkos::Min<long>(first));
  const long none = Kokkos::reduction_identity<long>::min();
  if (first != none) {
    const int q = static_cast<int>(first / n), i = static_cast<int>(first % n);
    auto row = [i](const auto& view) {
      return mirror_on_host(Kokkos::subview(view, i, Kokkos::ALL()));
    };
    std::ostringstream msg;
    msg.precision(6);
    msg << "particle " << i << " at step " << step_ << " (t = " << time_ << " s): ";
    if (q == kFaultEscaped) {
      msg << "left the specimen's bounding region: x = " << components(row(x), "m") << ", outside ";
      for (int k = 0; k < Dim; ++k) msg << (k ? " x " : "") << "[" << lo[k] << ", " << hi[k] << "]";
      msg << " m";
    } else {
      msg << "its " << fault_quantity_name(q) << " is not finite (NaN or infinite): x = " << components(row(x), "m")
          << ", v = " << components(row(v), "m/s") << ", omega = " << components(row(omega), "rad/s")
          << ", force = " << components(row(force), "N");
    }
    msg << "; the run is unstable (time step, loading speed or walls)";
    throw RuntimeError(msg.str());
  }
  if (config_.kinetic_energy_factor <= 0.0 || step_ == 0) return;  // the bookkeeping begins after step 0
  // In exact arithmetic kinetic <= initial + work in (elastic energy and losses are >= 0), so a
  // kinetic energy several times the energy put in was made by the integration: a blow-up.
  const double kinetic = kinetic_energy(particles_);
  sync_energy();
  const double put_in = std::max(0.0, energy_.initial + energy_.wall_work + energy_.gravity_work);
  if (!(kinetic > config_.kinetic_energy_factor * put_in)) return;
  Kokkos::MaxLoc<double, int>::value_type fastest;
  reduce_to_host("fastest_particle", particles_.count, KOKKOS_LAMBDA(int p, Kokkos::MaxLoc<double, int>::value_type& m) {
    double v2 = 0.0;
    for (int k = 0; k < Dim; ++k) v2 += v(p, k) * v(p, k);
    if (v2 > m.val || (v2 == m.val && p < m.loc)) { m.val = v2; m.loc = p; }
  }, Kokkos::MaxLoc<double, int>(fastest));
  std::ostringstream msg;
  msg.precision(6);
  msg << "kinetic-energy blow-up at step " << step_ << " (t = " << time_ << " s): kinetic energy " << kinetic
      << " J is above faults.kinetic_energy_factor = " << config_.kinetic_energy_factor
      << " times the energy put in (initial + work of walls and gravity, " << put_in << " J); fastest: particle "
      << fastest.loc << " at " << std::sqrt(fastest.val) << " m/s, x = "
      << components(mirror_on_host(Kokkos::subview(x, fastest.loc, Kokkos::ALL())), "m")
      << "; the run is unstable (time step, loading speed or walls)";
  throw RuntimeError(msg.str());
}

template <int Dim>
void Simulation<Dim>::evaluate_forces(double dt) {
  if (config_.flat_joints) {
    compute_contacts_with_joints(particles_, contacts_, joints_, cracks_, config_.joint_law, config_.law, dt,
                                 step_ + (dt > 0.0 ? 1 : 0), time_ + dt, tallies_.joint_lost);
  } else {
    compute_linear_contacts(particles_, contacts_, config_.law, dt, tallies_.linear_lost);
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
    sum_wall_partials(wall_partials_, wall_block_sums_, particles_.count, slots, tallies_.wall_sums);
  }
  tally_forces(slots);
  loads_on_host_ = false;
  energy_on_host_ = false;
  if (ae_ && config_.flat_joints) {  // the one read-back a step with acoustic emission adds
    DissipationSums lost;
    copy_to_host(lost, tallies_.joint_lost);
    cracks_since_ae_ |= lost.v[kCracksFormed] > 0.0;
  }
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
void Simulation<Dim>::sync_energy() const {
  if (energy_on_host_) return;
  using T = StepTallies;
  auto host = Kokkos::create_mirror_view(tallies_.energy);
  copy_to_host(host, tallies_.energy);
  energy_.damping = host(T::kDamping);
  energy_.slip_and_viscous = host(T::kSlipAndViscous);
  energy_.bond_breakage = host(T::kBondBreakage);
  energy_.wall_work = host(T::kWallWork);
  energy_on_host_ = true;
}

template <int Dim>
void Simulation<Dim>::sync_loads() const {
  if (loads_on_host_) return;
  using Col = WallColumn<Dim>;
  wall_loads_.assign(walls_.count, WallLoad<Dim>{});
  const int slots = wall_slots();
  if (slots > 0) {
    auto sums = Kokkos::create_mirror_view(tallies_.wall_sums);
    copy_to_host(sums, tallies_.wall_sums);
    for (int w = 0; w < slots; ++w) {
      const double* row = &sums(w * Col::kCount);
      auto& load = w < walls_.count ? wall_loads_[w] : membrane_load_;
      for (int k = 0; k < Dim; ++k) load.force[k] = row[Col::kForce + k];
      load.normal_force = row[Col::kNormalForce];
      load.stiffness = row[Col::kStiffness];
      load.elastic = row[Col::kElastic];
      load.power = row[Col::kPower];
    }
  }
  loads_on_host_ = true;
}

template <int Dim>
void Simulation<Dim>::step() {
  const double dt = dt_;
  half_kick(particles_, dt, config_.local_damping, true, tallies_.kick_work[0]);

  bool gravity_on = false;
  for (int k = 0; k < Dim; ++k) gravity_on |= config_.gravity[k] != 0.0;
  if (gravity_on) {
    auto v = particles_.v; auto mass = particles_.mass;
    Vec<Dim> g;
    for (int k = 0; k < Dim; ++k) g[k] = config_.gravity[k];
    double power = 0.0;
    reduce_to_host("gravity_power", particles_.count, KOKKOS_LAMBDA(int i, double& s) {
      for (int k = 0; k < Dim; ++k) s += mass(i) * g[k] * v(i, k);
    }, power);
    energy_.gravity_work += power * dt;  // x advanced by v dt exactly
  }

  for (int w = 0; w < walls_.count; ++w) {
    auto& wall = walls_.wall[w];
    wall.point += dt * wall.velocity;
    wall.radius += dt * wall.radial_velocity;
  }

  bool rebuilt = false;
  try {
    rebuilt = neighbors_.update_if_needed(particles_, contacts_);
  } catch (const RuntimeError&) {
    check_state();  // names the particle, where the search can only say that one is lost
    throw;
  }
  if (rebuilt) {
    after_rebuild();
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
  half_kick(particles_, dt, config_.local_damping, false, tallies_.kick_work[1]);
  tally_step(dt);
  ++step_;
  time_ += dt;
  if (config_.fault_check_interval > 0 && step_ % config_.fault_check_interval == 0) {
    check_state();
    check_energy_balance();
  }
}

template <int Dim>
void Simulation<Dim>::check_energy_balance() const {
  if (config_.energy_error_limit <= 0.0) return;
  const EnergyBalance e = energy();
  // Friction, dashpots and damping book what they take, so an integrator that makes energy is not
  // seen in the kinetic energy (docs/stability.md): it shows in the residual instead.
  const double throughput = std::max(e.initial + std::fabs(e.wall_work) + std::fabs(e.gravity_work), e.stored());
  const double residual = e.error();
  if (!(std::fabs(residual) > config_.energy_error_limit * throughput)) return;
  std::ostringstream msg;
  msg.precision(6);
  msg << "energy-balance error at step " << step_ << " (t = " << time_ << " s): the residual (stored + losses - initial"
      << " - work in) is " << residual << " J, " << std::fabs(residual) / throughput << " times the energy put in or"
      << " stored (" << throughput << " J), above faults.energy_error_limit = " << config_.energy_error_limit
      << "; the integration makes or loses energy: the run is unstable (time step, loading speed or walls)";
  throw RuntimeError(msg.str());
}

template <int Dim>
void Simulation<Dim>::run(long steps) {
  for (long s = 0; s < steps; ++s) step();
}

template <int Dim>
EnergyBalance Simulation<Dim>::energy() const {
  sync_energy();
  sync_loads();
  EnergyBalance e = energy_;
  e.kinetic = kinetic_energy(particles_);
  auto stored = contacts_.elastic_energy;
  double elastic = 0.0;
  reduce_to_host("elastic_energy", contacts_.count, KOKKOS_LAMBDA(int c, double& s) { s += stored(c); }, elastic);
  for (const auto& load : wall_loads_) elastic += load.elastic;
  if (membrane_) elastic += membrane_load_.elastic;
  e.elastic = elastic;
  return e;
}

template <int Dim>
int Simulation<Dim>::touching_contacts() const {
  auto touching = contacts_.touching;
  int count = 0;
  reduce_to_host("touching", contacts_.count, KOKKOS_LAMBDA(int c, int& s) { s += touching(c); }, count);
  return count;
}

template <int Dim>
double Simulation<Dim>::coordination() const {
  return 2.0 * touching_contacts() / particles_.count;
}

template <int Dim>
double Simulation<Dim>::mean_overlap() const {
  auto first = contacts_.first; auto second = contacts_.second; auto touching = contacts_.touching;
  auto x = particles_.x; auto radius = particles_.radius;
  double sum = 0.0;
  reduce_to_host("mean_overlap", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
    if (!touching(c)) return;
    const double d = norm(load<Dim>(x, second(c)) - load<Dim>(x, first(c)));
    s += radius(first(c)) + radius(second(c)) - d;
  }, sum);
  const int touching_count = touching_contacts();
  return touching_count > 0 ? sum / touching_count : 0.0;
}

template <int Dim>
double Simulation<Dim>::unbalanced_force_ratio() const {
  auto force = particles_.force;
  double unbalanced = 0.0;
  reduce_to_host("unbalanced", particles_.count, KOKKOS_LAMBDA(int i, double& s) {
    s += norm(load<Dim>(force, i));
  }, unbalanced);
  auto on_second = contacts_.force_on_second;
  auto touching = contacts_.touching;
  double contact = 0.0;
  reduce_to_host("contact_force", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
    if (touching(c)) s += norm(load<Dim>(on_second, c));
  }, contact);
  const int touching_count = touching_contacts();
  if (touching_count == 0 || contact == 0.0) return unbalanced > 0.0 ? 1.0 : 0.0;
  return (unbalanced / particles_.count) / (contact / touching_count);
}

// ---- Checkpoints (docs/checkpoint.md, What is saved) -----------------------------------------

namespace {

// The terms of the energy balance, named once for save and load.
template <class Energy, class Visit>
void visit_energy(Energy& e, Visit&& visit) {
  visit("slip_and_viscous", e.slip_and_viscous);
  visit("damping", e.damping);
  visit("bond_breakage", e.bond_breakage);
  visit("wall_work", e.wall_work);
  visit("gravity_work", e.gravity_work);
  visit("initial", e.initial);
}

template <int Dim>
void save_loads(StateWriter& w, const std::vector<WallLoad<Dim>>& loads) {
  std::vector<double> force, normal_force, stiffness, elastic, power;
  for (const auto& l : loads) {
    for (int k = 0; k < Dim; ++k) force.push_back(l.force[k]);
    normal_force.push_back(l.normal_force);
    stiffness.push_back(l.stiffness);
    elastic.push_back(l.elastic);
    power.push_back(l.power);
  }
  w.vector("force", force);
  w.vector("normal_force", normal_force);
  w.vector("stiffness", stiffness);
  w.vector("elastic", elastic);
  w.vector("power", power);
}

template <int Dim>
void load_loads(StateReader& r, std::vector<WallLoad<Dim>>& loads) {
  const auto force = r.vector<double>("force"), normal_force = r.vector<double>("normal_force");
  const auto stiffness = r.vector<double>("stiffness"), elastic = r.vector<double>("elastic");
  const auto power = r.vector<double>("power");
  const std::size_t n = normal_force.size();
  if (force.size() != n * Dim || stiffness.size() != n || elastic.size() != n || power.size() != n)
    r.fail("the wall loads have inconsistent lengths");
  loads.assign(n, WallLoad<Dim>{});
  for (std::size_t w = 0; w < n; ++w) {
    for (int k = 0; k < Dim; ++k) loads[w].force[k] = force[w * Dim + k];
    loads[w].normal_force = normal_force[w];
    loads[w].stiffness = stiffness[w];
    loads[w].elastic = elastic[w];
    loads[w].power = power[w];
  }
}

}  // namespace

template <int Dim>
void Simulation<Dim>::save_state(StateWriter& w) const {
  sync_energy();
  sync_loads();
  w.value("dimension", Dim);
  w.value("step", step_);
  w.value("time", time_);
  w.value("dt", dt_);
  w.value("critical_dt", critical_dt_);
  w.value("cracks_since_ae", cracks_since_ae_);
  {
    auto g = w.group("energy");
    visit_energy(energy_, [&w](const char* name, double v) { w.value(name, v); });
  }
  {
    const auto& p = particles_;
    auto g = w.group("particles");
    w.value("count", p.count);
    Particles<Dim>::visit_fields(p, [&w](const char* name, const auto& view) { w.view(name, view); });
  }
  {
    // The list itself, not only its history: a list rebuilt at the restart would order (and so
    // sum) the contacts differently from the uninterrupted run.
    const auto& c = contacts_;
    auto g = w.group("contacts");
    w.value("count", c.count);
    w.value("capacity", c.capacity);
    ContactStore<Dim>::visit_fields(c, [&w](const char* name, const auto& view, auto) { w.view(name, view); });
  }
  {
    auto g = w.group("neighbors");
    w.value("skin", neighbors_.skin());
    w.value("range", neighbors_.range());
    w.value("rebuilds", neighbors_.rebuilds());
    w.view("x_at_build", neighbors_.positions_at_build());
    w.view("r_at_build", neighbors_.radii_at_build());
  }
  {
    auto g = w.group("walls");
    std::vector<int> kind;
    std::vector<double> point, normal, velocity, radius, radial_velocity, friction;
    for (int i = 0; i < walls_.count; ++i) {
      const auto& wall = walls_.wall[i];
      kind.push_back(wall.kind);
      for (int k = 0; k < Dim; ++k) {
        point.push_back(wall.point[k]);
        normal.push_back(wall.normal[k]);
        velocity.push_back(wall.velocity[k]);
      }
      radius.push_back(wall.radius);
      radial_velocity.push_back(wall.radial_velocity);
      friction.push_back(wall.friction);
    }
    w.value("count", walls_.count);
    w.vector("kind", kind);
    w.vector("point", point);
    w.vector("normal", normal);
    w.vector("velocity", velocity);
    w.vector("radius", radius);
    w.vector("radial_velocity", radial_velocity);
    w.vector("friction", friction);
    w.view("shear", wall_shear_);
    {
      auto l = w.group("loads");
      save_loads<Dim>(w, wall_loads_);
    }
  }
  if (config_.flat_joints) {
    auto g = w.group("flat_joints");
    FlatJointStore<Dim>::visit_fields(joints_, [&w](const char* name, const auto& view) { w.view(name, view); });
    // Cracks not yet drained (the driver drains at its samples; a checkpoint may fall between).
    auto c = w.group("cracks");
    int count = 0;
    copy_to_host(count, cracks_.count);
    const int held = std::min(count, cracks_.capacity);
    const auto used = std::make_pair(0, held);
    w.value("count", count);
    w.value("capacity", cracks_.capacity);
    w.view("step", Kokkos::subview(cracks_.step, used));
    w.view("time", Kokkos::subview(cracks_.time, used));
    w.view("type", Kokkos::subview(cracks_.type, used));
    w.view("position", Kokkos::subview(cracks_.position, used, Kokkos::ALL()));
    w.view("where", Kokkos::subview(cracks_.where, used, Kokkos::ALL()));
  }
  if (ae_) {
    auto g = w.group("acoustic_emission");
    ae_->save_checkpoint(w);
  }
  if (membrane_) {
    {
      auto l = w.group("membrane_load");
      save_loads<Dim>(w, {membrane_load_});
    }
    auto g = w.group("membrane");
    membrane_->save_checkpoint(w);
  }
}

template <int Dim>
void Simulation<Dim>::load_state(StateReader& r) {
  if (r.integer("dimension") != Dim) r.fail("written by a " + std::to_string(r.integer("dimension")) + "D run");
  step_ = r.integer("step");
  time_ = r.real("time");
  dt_ = r.real("dt");
  critical_dt_ = r.real("critical_dt");
  cracks_since_ae_ = r.flag("cracks_since_ae");
  {
    auto g = r.group("energy");
    visit_energy(energy_, [&r](const char* name, double& v) { r.value_into(name, v); });
    using T = StepTallies;
    auto host = Kokkos::create_mirror_view(tallies_.energy);
    host(T::kDamping) = energy_.damping;
    host(T::kSlipAndViscous) = energy_.slip_and_viscous;
    host(T::kBondBreakage) = energy_.bond_breakage;
    host(T::kWallWork) = energy_.wall_work;
    copy_to_device(tallies_.energy, host);
    energy_on_host_ = true;
  }
  {
    // Into the existing Views: the driver shares them (particles() hands them out).
    const auto& p = particles_;
    auto g = r.group("particles");
    if (r.integer("count") != p.count)
      r.fail("holds " + std::to_string(r.integer("count")) + " particles, this run has " + std::to_string(p.count));
    Particles<Dim>::visit_fields(p, [&r](const char* name, const auto& view) { r.view_into(name, view); });
  }
  {
    auto& c = contacts_;
    auto g = r.group("contacts");
    c.count = static_cast<int>(r.integer("count"));
    c.capacity = static_cast<int>(r.integer("capacity"));
    ContactStore<Dim>::visit_fields(c, [&r](const char* name, auto& view, auto) {
      view = r.view<std::decay_t<decltype(view)>>(name, name);
    });
    if (c.row_start.extent(0) != static_cast<size_t>(particles_.count + 1) ||
        c.first.extent(0) != static_cast<size_t>(c.count) || c.shear_force.extent(0) != static_cast<size_t>(c.count) ||
        c.force_on_second.extent(0) != static_cast<size_t>(c.capacity))
      r.fail("the contact list does not fit its counts");
  }
  {
    auto g = r.group("neighbors");
    if (r.real("skin") != neighbors_.skin() || r.real("range") != neighbors_.range())
      r.fail("the neighbour search skin or range differs from this run's (another scene or specimen?)");
    neighbors_.restore(r.view<typename Particles<Dim>::Vectors>("x_at_build", "x_at_build"),
                       r.view<Kokkos::View<double*>>("r_at_build", "r_at_build"),
                       static_cast<int>(r.integer("rebuilds")));
  }
  {
    auto g = r.group("walls");
    if (r.integer("count") != walls_.count)
      r.fail("holds " + std::to_string(r.integer("count")) + " walls, this run has " + std::to_string(walls_.count));
    const auto kind = r.vector<int>("kind");
    const auto point = r.vector<double>("point"), normal = r.vector<double>("normal");
    const auto velocity = r.vector<double>("velocity"), radius = r.vector<double>("radius");
    const auto radial_velocity = r.vector<double>("radial_velocity"), friction = r.vector<double>("friction");
    const std::size_t n = walls_.count;
    if (kind.size() != n || point.size() != n * Dim || normal.size() != n * Dim || velocity.size() != n * Dim ||
        radius.size() != n || radial_velocity.size() != n || friction.size() != n)
      r.fail("the walls have inconsistent lengths");
    for (std::size_t i = 0; i < n; ++i) {
      auto& wall = walls_.wall[i];
      wall.kind = kind[i];
      for (int k = 0; k < Dim; ++k) {
        wall.point[k] = point[i * Dim + k];
        wall.normal[k] = normal[i * Dim + k];
        wall.velocity[k] = velocity[i * Dim + k];
      }
      wall.radius = radius[i];
      wall.radial_velocity = radial_velocity[i];
      wall.friction = friction[i];
    }
    r.view_into("shear", wall_shear_);
    Kokkos::deep_copy(wall_partials_.active, 1);  // the restored histories are read on the next step
    auto l = r.group("loads");
    load_loads<Dim>(r, wall_loads_);
  }
  if (config_.flat_joints) {
    auto g = r.group("flat_joints");
    FlatJointStore<Dim>::visit_fields(joints_, [&r](const char* name, auto& view) {
      view = r.view<std::decay_t<decltype(view)>>(name, std::string("fj_") + name);
    });
    if (joints_.is_joint.extent(0) != static_cast<size_t>(contacts_.count))
      r.fail("the flat joints do not match the contact list");
    auto c = r.group("cracks");
    if (r.integer("capacity") != cracks_.capacity)
      r.fail("crack buffer of " + std::to_string(r.integer("capacity")) + " records, this run has " +
             std::to_string(cracks_.capacity));
    const int count = static_cast<int>(r.integer("count"));
    const auto used = std::make_pair(0, std::min(count, cracks_.capacity));
    copy_to_device(cracks_.count, count);
    r.view_into("step", Kokkos::subview(cracks_.step, used));
    r.view_into("time", Kokkos::subview(cracks_.time, used));
    r.view_into("type", Kokkos::subview(cracks_.type, used));
    r.view_into("position", Kokkos::subview(cracks_.position, used, Kokkos::ALL()));
    r.view_into("where", Kokkos::subview(cracks_.where, used, Kokkos::ALL()));
  }
  if (ae_) {
    auto g = r.group("acoustic_emission");
    ae_->load_checkpoint(r);
  }
  if (membrane_) {
    {
      auto l = r.group("membrane_load");
      std::vector<WallLoad<Dim>> loads;
      load_loads<Dim>(r, loads);
      if (loads.size() != 1) r.fail("the membrane load is not one row");
      membrane_load_ = loads[0];
    }
    auto g = r.group("membrane");
    membrane_->load_checkpoint(r);
  }
  // The loads as the last evaluation's wall sums: the next step's wall work starts from them.
  using Col = WallColumn<Dim>;
  auto sums = Kokkos::create_mirror_view(tallies_.wall_sums);
  for (int w = 0; w < wall_slots(); ++w) {
    const WallLoad<Dim>& load = w < walls_.count ? wall_loads_[w] : membrane_load_;
    double* row = &sums(w * Col::kCount);
    for (int k = 0; k < Dim; ++k) row[Col::kForce + k] = load.force[k];
    row[Col::kNormalForce] = load.normal_force;
    row[Col::kStiffness] = load.stiffness;
    row[Col::kElastic] = load.elastic;
    row[Col::kPower] = load.power;
    row[Col::kDissipated] = 0.0;
  }
  copy_to_device(tallies_.wall_sums, sums);
  loads_on_host_ = true;
}

template class Simulation<2>;
template class Simulation<3>;

}  // namespace fjdem
