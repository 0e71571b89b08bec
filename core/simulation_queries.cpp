// What the driver asks of the time loop between steps (core/simulation.hpp): joint counts,
// energies and contact statistics.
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
  auto first = contacts_.first;
  const auto skip = ghosts();
  const bool skipping = skip.extent(0) > 0;  // a pair counts on the rank of its first particle
  const int elements = static_cast<int>(state.extent(1));
  int joints = 0, bonded_joints = 0;
  long bonded = 0;
  const int n = static_cast<int>(is_joint.extent(0));
  reduce_to_host("joint_counts", n, KOKKOS_LAMBDA(int c, int& j, int& bj) {
    if (!is_joint(c) || (skipping && skip(first(c)))) return;
    ++j;
    for (int e = 0; e < elements; ++e)
      if (state(c, e) == kBonded) { ++bj; break; }
  }, joints, bonded_joints);
  reduce_to_host("bonded_elements", n, KOKKOS_LAMBDA(int c, long& b) {
    if (!is_joint(c) || (skipping && skip(first(c)))) return;
    for (int e = 0; e < elements; ++e) b += state(c, e) == kBonded;
  }, bonded);
  long all[3] = {joints, bonded_joints, bonded};
  if (halo_) halo_->sum_over_ranks(all, 3);
  counts.joints = static_cast<int>(all[0]);
  counts.bonded_joints = static_cast<int>(all[1]);
  counts.bonded_elements = all[2];
  return counts;
}

template <int Dim>
EnergyBalance Simulation<Dim>::energy() const {
  sync_energy();
  sync_loads();
  EnergyBalance e = energy_;
  refresh_joint_energies();
  auto stored = contacts_.elastic_energy;
  double elastic = 0.0;
  if (!halo_) {
    e.kinetic = kinetic_energy(particles_);
    reduce_to_host("elastic_energy", contacts_.count, KOKKOS_LAMBDA(int c, double& s) { s += stored(c); }, elastic);
  } else {
    // This rank's part (its particles, the pairs of its first particles, its losses), summed
    // over the ranks. The walls' sums are the whole model's already.
    const auto skip = ghosts();
    auto first = contacts_.first;
    double part[6] = {kinetic_energy(particles_, skip), 0, e.damping, e.slip_and_viscous, e.bond_breakage,
                      e.gravity_work};
    reduce_to_host("elastic_energy_owned", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
      if (!skip(first(c))) s += stored(c);
    }, part[1]);
    halo_->sum_over_ranks(part, 6);
    e.kinetic = part[0];
    elastic = part[1];
    e.damping = part[2];
    e.slip_and_viscous = part[3];
    e.bond_breakage = part[4];
    e.gravity_work = part[5];
  }
  for (const auto& load : wall_loads_) elastic += load.elastic;
  if (membrane_) elastic += membrane_load_.elastic;
  e.elastic = elastic;
  return e;
}

template <int Dim>
int Simulation<Dim>::touching_contacts() const {
  auto touching = contacts_.touching;
  auto first = contacts_.first;
  const auto skip = ghosts();
  const bool skipping = skip.extent(0) > 0;
  int count = 0;
  reduce_to_host("touching", contacts_.count, KOKKOS_LAMBDA(int c, int& s) {
    if (!(skipping && skip(first(c)))) s += touching(c);
  }, count);
  if (!halo_) return count;
  long all = count;
  halo_->sum_over_ranks(&all, 1);
  return static_cast<int>(all);
}

template <int Dim>
double Simulation<Dim>::coordination() const {
  return 2.0 * touching_contacts() / (halo_ ? halo_->total_particles() : particles_.count);
}

template <int Dim>
double Simulation<Dim>::mean_overlap() const {
  auto first = contacts_.first; auto second = contacts_.second; auto touching = contacts_.touching;
  auto x = particles_.x; auto radius = particles_.radius;
  const auto skip = ghosts();
  const bool skipping = skip.extent(0) > 0;
  double sum = 0.0;
  reduce_to_host("mean_overlap", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
    if (!touching(c) || (skipping && skip(first(c)))) return;
    const double d = norm(load<Dim>(x, second(c)) - load<Dim>(x, first(c)));
    s += radius(first(c)) + radius(second(c)) - d;
  }, sum);
  if (halo_) halo_->sum_over_ranks(&sum, 1);
  const int touching_count = touching_contacts();
  return touching_count > 0 ? sum / touching_count : 0.0;
}

template <int Dim>
double Simulation<Dim>::unbalanced_force_ratio() const {
  auto force = particles_.force;
  const auto skip = ghosts();
  const bool skipping = skip.extent(0) > 0;
  double unbalanced = 0.0;
  reduce_to_host("unbalanced", particles_.count, KOKKOS_LAMBDA(int i, double& s) {
    if (!(skipping && skip(i))) s += norm(load<Dim>(force, i));
  }, unbalanced);
  auto on_second = contacts_.force_on_second;
  auto touching = contacts_.touching;
  auto first = contacts_.first;
  double contact = 0.0;
  reduce_to_host("contact_force", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
    if (touching(c) && !(skipping && skip(first(c)))) s += norm(load<Dim>(on_second, c));
  }, contact);
  if (halo_) {
    double sums[2] = {unbalanced, contact};
    halo_->sum_over_ranks(sums, 2);
    unbalanced = sums[0];
    contact = sums[1];
  }
  const int touching_count = touching_contacts();
  const int particles = halo_ ? halo_->total_particles() : particles_.count;
  if (touching_count == 0 || contact == 0.0) return unbalanced > 0.0 ? 1.0 : 0.0;
  return (unbalanced / particles) / (contact / touching_count);
}

// ---- Checkpoints (docs/checkpoint.md, What is saved) -----------------------------------------

// Defined here, instantiated here; the rest of Simulation is instantiated in core/simulation.cpp.
#define FJDEM_SIMULATION_QUERIES(Dim)                                   \
  template JointCounts Simulation<Dim>::joint_counts() const;           \
  template EnergyBalance Simulation<Dim>::energy() const;               \
  template int Simulation<Dim>::touching_contacts() const;              \
  template double Simulation<Dim>::coordination() const;                \
  template double Simulation<Dim>::mean_overlap() const;                \
  template double Simulation<Dim>::unbalanced_force_ratio() const;
FJDEM_SIMULATION_QUERIES(2)
FJDEM_SIMULATION_QUERIES(3)
#undef FJDEM_SIMULATION_QUERIES

}  // namespace fjdem
