// What an output frame shows of the flat joints (docs/output.md, Joint frames): the damage of each
// particle (the share of its installed bonded elements that have broken) and one row per joint
// (pair, state, bonded elements, forces). Computed on the device, and only when a frame is
// written: a run without frames launches none of these kernels.
#pragma once
#include <Kokkos_Core.hpp>
#include <cstdint>

#include "core/contacts.hpp"
#include "kernels/flat_joint.hpp"

namespace fjdem {

// State of a joint in a frame. Broken elements cannot heal, so a joint installed bonded goes
// intact -> partly broken -> broken; one installed unbonded stays unbonded. A joint deleted after
// full separation (kernels/flat_joint.hpp) has no row.
enum JointState : int { kJointUnbonded = 0, kJointIntact = 1, kJointPartlyBroken = 2, kJointBroken = 3 };

KOKKOS_INLINE_FUNCTION std::uint64_t pair_key(int first, int second) {
  return (static_cast<std::uint64_t>(first) << 32) | static_cast<std::uint32_t>(second);
}

template <int Dim>
KOKKOS_INLINE_FUNCTION int bonded_elements_of(const FlatJointStore<Dim>& j, int c) {
  int bonded = 0;
  for (int e = 0; e < static_cast<int>(j.state.extent(1)); ++e) bonded += j.state(c, e) == kBonded;
  return bonded;
}

// Intact bonded elements per particle, summed over its joints through the gather list (integers:
// the same on every backend).
template <int Dim>
Kokkos::View<int*> bonded_elements_per_particle(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j,
                                                int particles);
extern template Kokkos::View<int*> bonded_elements_per_particle<2>(const ContactStore<2>&, const FlatJointStore<2>&, int);
extern template Kokkos::View<int*> bonded_elements_per_particle<3>(const ContactStore<3>&, const FlatJointStore<3>&, int);

// damage(i) = 1 - intact / installed bonded elements of particle i; 0 for a particle that had none.
template <int Dim>
Kokkos::View<double*> particle_damage(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j,
                                      const Kokkos::View<int*>& installed);
extern template Kokkos::View<double*> particle_damage<2>(const ContactStore<2>&, const FlatJointStore<2>&,
                                                         const Kokkos::View<int*>&);
extern template Kokkos::View<double*> particle_damage<3>(const ContactStore<3>&, const FlatJointStore<3>&,
                                                         const Kokkos::View<int*>&);

// The pairs of the joints that carry bonded elements, as sorted pair keys. The contact list is
// ordered by (first, second), so compacting it in contact order gives sorted keys.
template <int Dim>
Kokkos::View<std::uint64_t*> bonded_joint_keys(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j);
extern template Kokkos::View<std::uint64_t*> bonded_joint_keys<2>(const ContactStore<2>&, const FlatJointStore<2>&);
extern template Kokkos::View<std::uint64_t*> bonded_joint_keys<3>(const ContactStore<3>&, const FlatJointStore<3>&);

// One row per joint of the current contact list, in contact order.
struct JointRows {
  int count = 0;
  Kokkos::View<std::int64_t* [2]> pairs;   // first, second particle
  Kokkos::View<std::int64_t*> state;       // JointState
  Kokkos::View<std::int64_t*> bonded;      // intact bonded elements
  Kokkos::View<double*> normal_force;      // N, sum over elements, tension > 0
  Kokkos::View<double*> shear_force;       // N, magnitude of the sum of element shear forces
};

template <int Dim>
JointRows joint_rows(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j,
                     const Kokkos::View<std::uint64_t*>& installed_bonded);
extern template JointRows joint_rows<2>(const ContactStore<2>&, const FlatJointStore<2>&,
                                        const Kokkos::View<std::uint64_t*>&);
extern template JointRows joint_rows<3>(const ContactStore<3>&, const FlatJointStore<3>&,
                                        const Kokkos::View<std::uint64_t*>&);

}  // namespace fjdem
