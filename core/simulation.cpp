#include "simulation.hpp"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <sstream>

#include "errors.hpp"
#include "kernels/integrate.hpp"

namespace fjdem {

template <int Dim>
double critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                          const ContactLaw& law, double reach) {
  auto x = p.x; auto radius = p.radius; auto mass = p.mass; auto inertia = p.inertia;
  auto start = s.particle_start; auto entries = s.particle_entries;
  auto first = s.first; auto second = s.second;
  double smallest = 1e300;
  Kokkos::parallel_reduce("critical_time_step", p.count, KOKKOS_LAMBDA(int i, double& m) {
    double kn_sum = 0.0, rot_sum = 0.0;
    for (int e = start(i); e < start(i + 1); ++e) {
      const int c = entries(e) >> 1;
      const double kn = pair_normal_stiffness<Dim>(radius(first(c)), radius(second(c)), law);
      kn_sum += kn;
      // Shear springs at the contact plus the bending stiffness of the interface,
      // kn sum Ae re^2 = kn A Rbar^2 / 3 (segment) or / 4 (disk).
      const double rbar = law.radius_multiplier * compat::min(radius(first(c)), radius(second(c)));
      rot_sum += kn / law.stiffness_ratio * radius(i) * radius(i) + kn * rbar * rbar / (Dim == 2 ? 3.0 : 4.0);
    }
    const Vec<Dim> xi = load<Dim>(x, i);
    for (int w = 0; w < walls.count; ++w) {
      if (wall_geometry<Dim>(walls.wall[w], xi, radius(i)).gap > reach) continue;
      const double kn = wall_normal_stiffness<Dim>(radius(i), law);
      kn_sum += kn;
      rot_sum += kn / law.stiffness_ratio * radius(i) * radius(i);
    }
    // A free particle is bounded by the stiffest contact it can make (a wall contact).
    const double k_free = wall_normal_stiffness<Dim>(radius(i), law);
    kn_sum = compat::max(kn_sum, k_free);
    rot_sum = compat::max(rot_sum, k_free / law.stiffness_ratio * radius(i) * radius(i));
    const double dt_i = compat::min(compat::sqrt(mass(i) / kn_sum), compat::sqrt(inertia(i) / rot_sum));
    if (dt_i < m) m = dt_i;
  }, Kokkos::Min<double>(smallest));
  return smallest;
}

template <int Dim>
Simulation<Dim>::Simulation(Particles<Dim> particles, WallSet<Dim> walls, const SimulationConfig& config)
    : particles_(particles), walls_(walls), config_(config), neighbors_(0.0, 0.0) {
  const int n = particles_.count;
  if (n < 1) throw InputError("a simulation needs at least one particle");
  if (walls_.count > kMaxWalls) throw InputError("at most " + std::to_string(kMaxWalls) + " walls");
  double skin = config_.skin;
  if (skin <= 0.0) {
    double sum = 0.0;
    auto radius = particles_.radius;
    Kokkos::parallel_reduce("mean_radius", n, KOKKOS_LAMBDA(int i, double& s) { s += radius(i); }, sum);
    skin = 0.2 * sum / n;
  }
  neighbors_ = NeighborSearch<Dim>(skin, config_.range);
  wall_shear_ = Kokkos::View<double***>("wall_shear", n, kMaxWalls, Dim);
  wall_partial_ = Kokkos::View<double***>("wall_partial", n, kMaxWalls, WallColumn<Dim>::kCount);
  wall_block_sums_ = Kokkos::View<double***>("wall_block_sums", (n + kWallBlock - 1) / kWallBlock, kMaxWalls,
                                             WallColumn<Dim>::kCount);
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
  check_bounds();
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
  Kokkos::parallel_reduce("joint_counts", n, KOKKOS_LAMBDA(int c, int& j, int& bj) {
    if (!is_joint(c)) return;
    ++j;
    for (int e = 0; e < elements; ++e)
      if (state(c, e) == kBonded) { ++bj; break; }
  }, joints, bonded_joints);
  Kokkos::parallel_reduce("bonded_elements", n, KOKKOS_LAMBDA(int c, long& b) {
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
  auto j = joints_;
  auto first = contacts_.first; auto second = contacts_.second; auto shear = contacts_.shear_force;
  auto x = particles_.x; auto radius = particles_.radius;
  const int elements = config_.joint_law.element_count(Dim);
  Kokkos::parallel_for("install_flat_joints", contacts_.count, KOKKOS_LAMBDA(int c) {
    const int a = first(c), b = second(c);
    const double gap = norm(load<Dim>(x, b) - load<Dim>(x, a)) - radius(a) - radius(b);
    if (gap >= how.installation_gap) return;
    j.is_joint(c) = 1;
    const bool bonded = pair_uniform(how.seed, a, b) < how.bonded_fraction;
    for (int e = 0; e < elements; ++e) {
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
  update_time_step();
  return joint_counts();
}

template <int Dim>
std::vector<Crack> Simulation<Dim>::drain_cracks() {
  std::vector<Crack> out;
  if (!config_.flat_joints) return out;
  int count = 0;
  Kokkos::deep_copy(count, cracks_.count);
  if (count == 0) return out;
  if (count > cracks_.capacity)
    throw RuntimeError(std::to_string(count) + " cracks between two drains exceed the crack buffer (" +
                       std::to_string(cracks_.capacity) + "): sample more often (output.sample_interval)");
  auto step = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cracks_.step);
  auto time = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cracks_.time);
  auto type = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cracks_.type);
  auto position = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cracks_.position);
  auto where = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cracks_.where);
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
}

template <int Dim>
void Simulation<Dim>::check_bounds() const {
  bool checked = false;
  for (int k = 0; k < Dim; ++k) checked |= config_.bounds_hi[k] > config_.bounds_lo[k];
  if (!checked) return;
  auto x = particles_.x;
  Vec<Dim> lo, hi;  // plain vectors in the kernel (no std::array on a device)
  for (int k = 0; k < Dim; ++k) {
    lo[k] = config_.bounds_lo[k];
    hi[k] = config_.bounds_hi[k];
  }
  int escaped = 0;
  Kokkos::parallel_reduce("escaped", particles_.count, KOKKOS_LAMBDA(int i, int& count) {
    for (int k = 0; k < Dim; ++k)
      if (!(x(i, k) >= lo[k] && x(i, k) <= hi[k])) { ++count; break; }
  }, escaped);
  if (escaped > 0)
    throw RuntimeError(std::to_string(escaped) + " particle(s) left the specimen's bounding region at step " +
                       std::to_string(step_) + ": the run is unstable (time step, loading speed or walls)");
}

template <int Dim>
void Simulation<Dim>::evaluate_forces(double dt) {
  if (config_.flat_joints) {
    const auto lost = compute_contacts_with_joints(particles_, contacts_, joints_, cracks_, config_.joint_law,
                                                   config_.law, dt, step_ + (dt > 0.0 ? 1 : 0), time_ + dt);
    energy_.slip_and_viscous += lost.v[kSlipLoss];
    energy_.bond_breakage += lost.v[kBreakageLoss];
    cracks_since_ae_ |= lost.v[kCracksFormed] > 0.0;
  } else {
    energy_.slip_and_viscous += compute_linear_contacts(particles_, contacts_, config_.law, dt);
  }
  Vec<Dim> gravity;
  for (int k = 0; k < Dim; ++k) gravity[k] = config_.gravity[k];
  gather_contact_forces(particles_, contacts_, gravity);
  wall_loads_.assign(walls_.count, WallLoad<Dim>{});
  if (walls_.count == 0) return;
  add_wall_forces(particles_, walls_, config_.law, dt, wall_shear_, wall_partial_);
  const auto sums = sum_wall_partials(wall_partial_, wall_block_sums_, particles_.count, walls_.count);
  using Col = WallColumn<Dim>;
  for (int w = 0; w < walls_.count; ++w) {
    const double* row = &sums[w * Col::kCount];
    auto& load = wall_loads_[w];
    for (int k = 0; k < Dim; ++k) load.force[k] = row[Col::kForce + k];
    load.normal_force = row[Col::kNormalForce];
    load.stiffness = row[Col::kStiffness];
    load.elastic = row[Col::kElastic];
    load.power = row[Col::kPower];
    energy_.slip_and_viscous += row[Col::kDissipated];
  }
}

template <int Dim>
void Simulation<Dim>::step() {
  const double dt = dt_;
  energy_.damping -= half_kick(particles_, dt, config_.local_damping, true);

  bool gravity_on = false;
  for (int k = 0; k < Dim; ++k) gravity_on |= config_.gravity[k] != 0.0;
  if (gravity_on) {
    auto v = particles_.v; auto mass = particles_.mass;
    Vec<Dim> g;
    for (int k = 0; k < Dim; ++k) g[k] = config_.gravity[k];
    double power = 0.0;
    Kokkos::parallel_reduce("gravity_power", particles_.count, KOKKOS_LAMBDA(int i, double& s) {
      for (int k = 0; k < Dim; ++k) s += mass(i) * g[k] * v(i, k);
    }, power);
    energy_.gravity_work += power * dt;  // x advanced by v dt exactly
  }

  double power_before[kMaxWalls];
  for (int w = 0; w < walls_.count; ++w) {
    auto& wall = walls_.wall[w];
    power_before[w] = wall_loads_[w].power;
    wall.point += dt * wall.velocity;
    wall.radius += dt * wall.radial_velocity;
  }

  if (neighbors_.update_if_needed(particles_, contacts_)) {
    after_rebuild();
    update_time_step();
  }
  evaluate_forces(dt);
  if (ae_) {
    // The cracks of this step are still in the buffer (drains happen between steps).
    ae_->after_forces(particles_, contacts_, cracks_, cracks_since_ae_, step_ + 1, time_ + dt, dt);
    cracks_since_ae_ = false;
  }
  // Trapezoid rule over the step; the power is re-evaluated with the same wall velocity.
  for (int w = 0; w < walls_.count; ++w) energy_.wall_work += 0.5 * (power_before[w] + wall_loads_[w].power) * dt;

  energy_.damping -= half_kick(particles_, dt, config_.local_damping, false);
  ++step_;
  time_ += dt;
}

template <int Dim>
void Simulation<Dim>::run(long steps) {
  for (long s = 0; s < steps; ++s) step();
}

template <int Dim>
EnergyBalance Simulation<Dim>::energy() const {
  EnergyBalance e = energy_;
  e.kinetic = kinetic_energy(particles_);
  auto stored = contacts_.elastic_energy;
  double elastic = 0.0;
  Kokkos::parallel_reduce("elastic_energy", contacts_.count, KOKKOS_LAMBDA(int c, double& s) { s += stored(c); }, elastic);
  for (const auto& load : wall_loads_) elastic += load.elastic;
  e.elastic = elastic;
  return e;
}

template <int Dim>
int Simulation<Dim>::touching_contacts() const {
  auto touching = contacts_.touching;
  int count = 0;
  Kokkos::parallel_reduce("touching", contacts_.count, KOKKOS_LAMBDA(int c, int& s) { s += touching(c); }, count);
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
  Kokkos::parallel_reduce("mean_overlap", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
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
  Kokkos::parallel_reduce("unbalanced", particles_.count, KOKKOS_LAMBDA(int i, double& s) {
    s += norm(load<Dim>(force, i));
  }, unbalanced);
  auto magnitude = contacts_.force_magnitude;
  auto touching = contacts_.touching;
  double contact = 0.0;
  Kokkos::parallel_reduce("contact_force", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
    if (touching(c)) s += magnitude(c);
  }, contact);
  const int touching_count = touching_contacts();
  if (touching_count == 0 || contact == 0.0) return unbalanced > 0.0 ? 1.0 : 0.0;
  return (unbalanced / particles_.count) / (contact / touching_count);
}

template double critical_time_step<2>(const Particles<2>&, const ContactStore<2>&, const WallSet<2>&, const ContactLaw&, double);
template double critical_time_step<3>(const Particles<3>&, const ContactStore<3>&, const WallSet<3>&, const ContactLaw&, double);
template class Simulation<2>;
template class Simulation<3>;

}  // namespace fjdem
