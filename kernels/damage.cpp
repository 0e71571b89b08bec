// Frame kernels of the flat joints (kernels/damage.hpp), compiled once for Dim = 2 and 3.
#include "kernels/damage.hpp"
#include "core/transfer.hpp"

namespace fjdem {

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

template <int Dim>
Kokkos::View<std::uint64_t*> bonded_joint_keys(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j) {
  auto first = s.first; auto second = s.second;
  int count = 0;
  reduce_to_host("count_bonded_joints", s.count, KOKKOS_LAMBDA(int c, int& n) {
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

template <int Dim>
JointRows joint_rows(const ContactStore<Dim>& s, const FlatJointStore<Dim>& j,
                     const Kokkos::View<std::uint64_t*>& installed_bonded) {
  JointRows rows;
  reduce_to_host("count_joints", s.count, KOKKOS_LAMBDA(int c, int& n) { n += j.is_joint(c); }, rows.count);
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

template Kokkos::View<int*> bonded_elements_per_particle<2>(const ContactStore<2>&, const FlatJointStore<2>&, int);
template Kokkos::View<double*> particle_damage<2>(const ContactStore<2>&, const FlatJointStore<2>&,
                                                  const Kokkos::View<int*>&);
template Kokkos::View<std::uint64_t*> bonded_joint_keys<2>(const ContactStore<2>&, const FlatJointStore<2>&);
template JointRows joint_rows<2>(const ContactStore<2>&, const FlatJointStore<2>&,
                                 const Kokkos::View<std::uint64_t*>&);
template Kokkos::View<int*> bonded_elements_per_particle<3>(const ContactStore<3>&, const FlatJointStore<3>&, int);
template Kokkos::View<double*> particle_damage<3>(const ContactStore<3>&, const FlatJointStore<3>&,
                                                  const Kokkos::View<int*>&);
template Kokkos::View<std::uint64_t*> bonded_joint_keys<3>(const ContactStore<3>&, const FlatJointStore<3>&);
template JointRows joint_rows<3>(const ContactStore<3>&, const FlatJointStore<3>&,
                                 const Kokkos::View<std::uint64_t*>&);

}  // namespace fjdem
