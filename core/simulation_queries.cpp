// What the driver asks of the time loop between steps (core/simulation.hpp): joint counts,
// energies, contact statistics, and the fault and energy-balance checks.
#include "core/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/errors.hpp"
#include "core/transfer.hpp"
#include "kernels/integrate.hpp"

namespace fjdem {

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

// Defined here, instantiated here; the rest of Simulation is instantiated in core/simulation.cpp.
#define FJDEM_SIMULATION_QUERIES(Dim)                                   \
  template JointCounts Simulation<Dim>::joint_counts() const;           \
  template void Simulation<Dim>::check_state() const;                   \
  template void Simulation<Dim>::check_energy_balance() const;          \
  template EnergyBalance Simulation<Dim>::energy() const;               \
  template int Simulation<Dim>::touching_contacts() const;              \
  template double Simulation<Dim>::coordination() const;                \
  template double Simulation<Dim>::mean_overlap() const;                \
  template double Simulation<Dim>::unbalanced_force_ratio() const;
FJDEM_SIMULATION_QUERIES(2)
FJDEM_SIMULATION_QUERIES(3)
#undef FJDEM_SIMULATION_QUERIES

}  // namespace fjdem
