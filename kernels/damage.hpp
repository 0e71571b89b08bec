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
                                                int particles) {
  Kokkos::View<int*> bonded("bonded_per_particle", particles);
  auto start = s.particle_start; auto entries = s.particle_entries;
  Kokkos::parallel_for("bonded_per_particle", particles, KOKKOS_LAMBDA(int i) {
    int sum = 0;
    for (int e = start(i); e < start(i + 1); ++e) {
      const int c = entries(e) >> 1;
      if (j.is_joint(c)) sum += bonded_elements_of<Dim>(j, c);
    }
    bonded(i) = sum;
  });
  return bonded;
}

// damage(i) = 1 - intact / installed bonded elements of particle i; 0 for a particle that had none.
template <int Dim>
Kokkos::View<double*> particle_damage(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j,
                                      const Kokkos::View<int*>& installed) {
  const int particles = static_cast<int>(installed.extent(0));
  const auto intact = bonded_elements_per_particle<Dim>(s, j, particles);
  Kokkos::View<double*> damage("damage", particles);
  Kokkos::parallel_for("particle_damage", particles, KOKKOS_LAMBDA(int i) {
    damage(i) = installed(i) > 0 ? 1.0 - static_cast<double>(intact(i)) / installed(i) : 0.0;
  });
  return damage;
}

// The pairs of the joints that carry bonded elements, as sorted pair keys. The contact list is
// ordered by (first, second), so compacting it in contact order gives sorted keys.
template <int Dim>
Kokkos::View<std::uint64_t*> bonded_joint_keys(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j) {
  auto first = s.first; auto second = s.second;
  int count = 0;
  Kokkos::parallel_reduce("count_bonded_joints", s.count, KOKKOS_LAMBDA(int c, int& n) {
    n += j.is_joint(c) && bonded_elements_of<Dim>(j, c) > 0;
  }, count);
  Kokkos::View<std::uint64_t*> keys("bonded_joint_keys", count);
  Kokkos::parallel_scan("bonded_joint_keys", s.count, KOKKOS_LAMBDA(int c, int& slot, bool final) {
    const bool bonded = j.is_joint(c) && bonded_elements_of<Dim>(j, c) > 0;
    if (final && bonded) keys(slot) = pair_key(first(c), second(c));
    slot += bonded;
  });
  return keys;
}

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
                     const Kokkos::View<std::uint64_t*>& installed_bonded) {
  JointRows rows;
  Kokkos::parallel_reduce("count_joints", s.count, KOKKOS_LAMBDA(int c, int& n) { n += j.is_joint(c); }, rows.count);
  rows.pairs = Kokkos::View<std::int64_t* [2]>("joint_pairs", rows.count);
  rows.state = Kokkos::View<std::int64_t*>("joint_state", rows.count);
  rows.bonded = Kokkos::View<std::int64_t*>("joint_bonded", rows.count);
  rows.normal_force = Kokkos::View<double*>("joint_normal_force", rows.count);
  rows.shear_force = Kokkos::View<double*>("joint_shear_force", rows.count);
  auto first = s.first; auto second = s.second;
  auto pairs = rows.pairs; auto state = rows.state; auto bonded = rows.bonded;
  auto normal = rows.normal_force; auto shear = rows.shear_force;
  const int keys = static_cast<int>(installed_bonded.extent(0));
  const int elements = static_cast<int>(j.state.extent(1));
  Kokkos::parallel_scan("joint_rows", s.count, KOKKOS_LAMBDA(int c, int& slot, bool final) {
    if (!j.is_joint(c)) return;
    if (final) {
      const std::uint64_t key = pair_key(first(c), second(c));
      int lo = 0, hi = keys - 1;
      bool was_bonded = false;
      while (lo <= hi && !was_bonded) {
        const int mid = (lo + hi) / 2;
        if (installed_bonded(mid) < key) lo = mid + 1;
        else if (installed_bonded(mid) > key) hi = mid - 1;
        else was_bonded = true;
      }
      const int intact = bonded_elements_of<Dim>(j, c);
      pairs(slot, 0) = first(c);
      pairs(slot, 1) = second(c);
      state(slot) = !was_bonded ? kJointUnbonded
                    : intact == elements ? kJointIntact
                    : intact > 0 ? kJointPartlyBroken
                    : kJointBroken;
      bonded(slot) = intact;
      double fn = 0.0, fs[2] = {0.0, 0.0};
      for (int e = 0; e < elements; ++e) {
        fn += j.normal_force(c, e);
        for (int k = 0; k < Dim - 1; ++k) fs[k] += j.shear_force(c, e * (Dim - 1) + k);
      }
      normal(slot) = fn;
      shear(slot) = compat::sqrt(fs[0] * fs[0] + fs[1] * fs[1]);
    }
    ++slot;
  });
  return rows;
}

}  // namespace fjdem
