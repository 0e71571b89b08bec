// The flat-joint launches (declared, with their contracts, in kernels/flat_joint.hpp), compiled
// once for Dim = 2 and 3.
#include "kernels/flat_joint.hpp"

#include <string>

namespace fjdem {

template <int Dim>
void remap_flat_joints(FlatJointStore<Dim>& j, const Kokkos::View<int*>& previous) {
  FlatJointStore<Dim>::visit_fields(j, [&](const char* name, auto& view) {
    view = remap_rows(view, previous, (std::string("fj_") + name).c_str());
  });
}

template <int Dim>
FlatJointStore<Dim> allocate_flat_joints(int contacts, int elements) {
  FlatJointStore<Dim> j;
  j.is_joint = Kokkos::View<int*>("fj_is_joint", contacts);
  j.frame = Kokkos::View<double**>("fj_frame", contacts, Dim == 3 ? 3 : 1);
  j.state = Kokkos::View<int**>("fj_state", contacts, elements);
  j.gap = Kokkos::View<double**>("fj_gap", contacts, elements);
  j.normal_force = Kokkos::View<double**>("fj_normal_force", contacts, elements);
  j.shear_force = Kokkos::View<double**>("fj_shear_force", contacts, elements * (Dim - 1));
  return j;
}

template <int Dim>
void compute_contacts_with_joints(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& joints,
                                  const CrackBuffer<Dim>& cracks, const FlatJointLaw& fj, const ContactLaw& law,
                                  double dt, long step, double time, const Kokkos::View<DissipationSums>& total) {
  auto x = p.x; auto v = p.v; auto omega = p.omega; auto radius = p.radius; auto mass = p.mass;
  auto first = s.first; auto second = s.second; auto shear = s.shear_force;
  auto force = s.force_on_second; auto m_first = s.moment_on_first; auto m_second = s.moment_on_second;
  auto energy = s.elastic_energy; auto touching = s.touching;
  const ElementTable table = element_table(fj);
  Kokkos::parallel_reduce("flat_joint_contacts", s.count, KOKKOS_LAMBDA(int c, DissipationSums& lost) {
    const int a = first(c), b = second(c);
    const Vec<Dim> xa = load<Dim>(x, a), xb = load<Dim>(x, b);
    const bool joint = joints.is_joint(c);
    if (!joint) {
      // Most listed pairs that are not joints are apart with no shear spring: nothing acts
      // (linear_contact_law's own shortcut), so neither velocities nor the contact point are needed.
      const Vec<Dim> fs = load<Dim>(shear, c);
      if (dot(fs, fs) == 0.0 && norm(xb - xa) - radius(a) - radius(b) >= 0.0) {
        store<Dim>(force, c, Vec<Dim>::zero());
        store<kSpinDim<Dim>>(m_first, c, Spin<Dim>::zero());
        store<kSpinDim<Dim>>(m_second, c, Spin<Dim>::zero());
        energy(c) = 0.0;
        touching(c) = 0;
        return;
      }
    }
    const Spin<Dim> wa = load<kSpinDim<Dim>>(omega, a), wb = load<kSpinDim<Dim>>(omega, b);
    const auto g = pair_geometry<Dim>(xa, load<Dim>(v, a), wa, radius(a), xb, load<Dim>(v, b), wb, radius(b));
    Vec<Dim> f_b;
    Spin<Dim> m_a, m_b;
    if (joint) {
      Vec<Dim> t1 = Vec<Dim>::zero();
      if constexpr (Dim == 3) t1 = Vec<3>{{joints.frame(c, 0), joints.frame(c, 1), joints.frame(c, 2)}};
      const ElementAccess<Dim> elem(joints, cracks, c, a, b, step, time);
      const auto out = flat_joint_step<Dim>(fj, table, xa, wa, radius(a), xb, wb, radius(b), g, dt, t1, elem);
      if constexpr (Dim == 3)
        for (int k = 0; k < 3; ++k) joints.frame(c, k) = t1[k];
      f_b = out.force_on_b;
      m_a = out.moment_on_a;
      m_b = out.moment_on_b;
      if (out.separated) energy(c) = 0.0;  // a joint's own energy: store_joint_energies
      touching(c) = out.touching ? 1 : 0;
      lost += out.lost;
      if (out.separated) joints.is_joint(c) = 0;  // spec: a fully broken, open joint is deleted
      // The linear shear history of a joint stays at the zero its installation wrote, so that a
      // deleted joint's contact starts without one.
    } else {
      Vec<Dim> fs = load<Dim>(shear, c);
      const auto f = linear_pair_force<Dim>(g, xa, radius(a), mass(a), xb, radius(b), mass(b), law, dt, fs);
      store<Dim>(shear, c, fs);
      f_b = f.contact.on_b;
      m_a = f.moment_on_a;
      m_b = f.moment_on_b;
      energy(c) = f.contact.elastic_energy;
      touching(c) = f.contact.touching ? 1 : 0;
      DissipationSums d;
      d.v[kSlipLoss] = f.contact.dissipated;
      lost += d;
    }
    store<Dim>(force, c, f_b);
    store<kSpinDim<Dim>>(m_first, c, m_a);
    store<kSpinDim<Dim>>(m_second, c, m_b);
  }, Kokkos::Sum<DissipationSums, Kokkos::DefaultExecutionSpace::memory_space>(total));
}

template <int Dim>
void store_joint_energies(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& joints,
                          const FlatJointLaw& fj) {
  auto radius = p.radius; auto first = s.first; auto second = s.second; auto energy = s.elastic_energy;
  const ElementTable table = element_table(fj);
  const CrackBuffer<Dim> no_cracks;  // not written: the energy only reads the elements
  Kokkos::parallel_for("joint_energies", s.count, KOKKOS_LAMBDA(int c) {
    if (!joints.is_joint(c)) return;
    const ElementAccess<Dim> elem(joints, no_cracks, c, first(c), second(c), 0, 0.0);
    energy(c) = joint_elastic_energy<Dim>(fj, table, radius(first(c)), radius(second(c)), elem);
  });
}

template void store_joint_energies<2>(const Particles<2>&, const ContactStore<2>&, const FlatJointStore<2>&,
                                      const FlatJointLaw&);
template void store_joint_energies<3>(const Particles<3>&, const ContactStore<3>&, const FlatJointStore<3>&,
                                      const FlatJointLaw&);
template void remap_flat_joints<2>(FlatJointStore<2>& j, const Kokkos::View<int*>& previous);
template void remap_flat_joints<3>(FlatJointStore<3>& j, const Kokkos::View<int*>& previous);
template FlatJointStore<2> allocate_flat_joints<2>(int contacts, int elements);
template FlatJointStore<3> allocate_flat_joints<3>(int contacts, int elements);
template void compute_contacts_with_joints<2>(const Particles<2>&, const ContactStore<2>&, const FlatJointStore<2>&,
                                              const CrackBuffer<2>&, const FlatJointLaw&, const ContactLaw&, double,
                                              long, double, const Kokkos::View<DissipationSums>&);
template void compute_contacts_with_joints<3>(const Particles<3>&, const ContactStore<3>&, const FlatJointStore<3>&,
                                              const CrackBuffer<3>&, const FlatJointLaw&, const ContactLaw&, double,
                                              long, double, const Kokkos::View<DissipationSums>&);

}  // namespace fjdem
