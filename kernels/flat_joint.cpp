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

// Contacts per work item of the force kernel. On the host, a batch's joints first form their
// motion (square roots and divisions that their elements wait for) and then run their element
// loops, so that the chains of different joints overlap; the batch's losses are then summed in
// contact order, as one contact per item sums them. A GPU thread takes one contact.
#if defined(KOKKOS_ENABLE_CUDA) || defined(KOKKOS_ENABLE_HIP) || defined(KOKKOS_ENABLE_SYCL)
constexpr int kJointBatch = 1;
#else
constexpr int kJointBatch = 32;
#endif

template <int Dim>
void compute_contacts_with_joints(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& joints,
                                  const CrackBuffer<Dim>& cracks, const FlatJointLaw& fj, const ContactLaw& law,
                                  double dt, long step, double time, const Kokkos::View<DissipationSums>& total,
                                  const Kokkos::View<unsigned char*>& skip) {
  const bool skipping = skip.extent(0) > 0;
  auto x = p.x; auto v = p.v; auto omega = p.omega; auto radius = p.radius; auto mass = p.mass;
  auto first = s.first; auto second = s.second; auto shear = s.shear_force;
  auto force = s.force_on_second; auto m_first = s.moment_on_first; auto m_second = s.moment_on_second;
  auto energy = s.elastic_energy; auto touching = s.touching;
  const ElementTable table = element_table(fj);
  const int count = s.count, batches = (count + kJointBatch - 1) / kJointBatch;
  Kokkos::parallel_reduce("flat_joint_contacts", batches, KOKKOS_LAMBDA(int batch, DissipationSums& lost) {
    const int begin = batch * kJointBatch, end = compat::min(begin + kJointBatch, count);
    DissipationSums contact_lost[kJointBatch];
    // The joints of the batch whose elements are still to run, with what they need.
    struct Pending {
      int c, a, b;
      Vec<Dim> xa, xb, t1;
      PairGeometry<Dim> g;
      JointMotion<Dim> m;
    } pending[kJointBatch];
    int pending_count = 0;
    auto store_result = [&](int c, const Vec<Dim>& f_b, const Spin<Dim>& m_a, const Spin<Dim>& m_b) {
      store<Dim>(force, c, f_b);
      store<kSpinDim<Dim>>(m_first, c, m_a);
      store<kSpinDim<Dim>>(m_second, c, m_b);
    };
    auto finish_joint = [&](int c, const JointStep<Dim>& out) {
      store_result(c, out.force_on_b, out.moment_on_a, out.moment_on_b);
      if (out.separated) energy(c) = 0.0;  // a joint's own energy: store_joint_energies
      touching(c) = out.touching ? 1 : 0;
      if (out.separated) joints.is_joint(c) = 0;  // spec: a fully broken, open joint is deleted
      // The linear shear history of a joint stays at the zero its installation wrote, so that a
      // deleted joint's contact starts without one.
      contact_lost[c - begin] = out.lost;
    };
    for (int c = begin; c < end; ++c) {
      const int a = first(c), b = second(c);
      const Vec<Dim> xa = load<Dim>(x, a), xb = load<Dim>(x, b);
      const bool joint = joints.is_joint(c);
      if (!joint) {
        // Most listed pairs that are not joints are apart with no shear spring: nothing acts
        // (linear_contact_law's own shortcut), so neither velocities nor the contact point are needed.
        const Vec<Dim> fs = load<Dim>(shear, c);
        if (dot(fs, fs) == 0.0 && norm(xb - xa) - radius(a) - radius(b) >= 0.0) {
          store_result(c, Vec<Dim>::zero(), Spin<Dim>::zero(), Spin<Dim>::zero());
          energy(c) = 0.0;
          touching(c) = 0;
          continue;
        }
      }
      const Spin<Dim> wa = load<kSpinDim<Dim>>(omega, a), wb = load<kSpinDim<Dim>>(omega, b);
      const auto g = pair_geometry<Dim>(xa, load<Dim>(v, a), wa, radius(a), xb, load<Dim>(v, b), wb, radius(b));
      if (joint) {
        const JointScales scales = joint_scales<Dim>(fj, radius(a), radius(b));
        if (fj.torn_off(g.gap)) {
          const ElementAccess<Dim> elem(joints, cracks, c, a, b, step, time);
          finish_joint(c, tear_off_joint<Dim>(fj, table, scales, g, elem));
          continue;
        }
        Pending& j = pending[pending_count++];
        j.c = c;
        j.a = a;
        j.b = b;
        j.xa = xa;
        j.xb = xb;
        j.g = g;
        j.t1 = Vec<Dim>::zero();
        if constexpr (Dim == 3) j.t1 = Vec<3>{{joints.frame(c, 0), joints.frame(c, 1), joints.frame(c, 2)}};
        j.m = joint_motion<Dim>(fj, scales, wa, wb, g, dt, j.t1);
        if constexpr (Dim == 3)
          for (int k = 0; k < 3; ++k) joints.frame(c, k) = j.t1[k];
      } else {
        Vec<Dim> fs = load<Dim>(shear, c);
        const auto f = linear_pair_force<Dim>(g, xa, radius(a), mass(a), xb, radius(b), mass(b), law, dt, fs);
        store<Dim>(shear, c, fs);
        store_result(c, f.contact.on_b, f.moment_on_a, f.moment_on_b);
        energy(c) = f.contact.elastic_energy;
        touching(c) = f.contact.touching ? 1 : 0;
        contact_lost[c - begin].v[kSlipLoss] = f.contact.dissipated;
      }
    }
    for (int k = 0; k < pending_count; ++k) {
      const Pending& j = pending[k];
      const ElementAccess<Dim> elem(joints, cracks, j.c, j.a, j.b, step, time);
      finish_joint(j.c, joint_elements<Dim>(fj, table, j.m, j.xa, j.xb, j.g, j.t1, elem));
    }
    for (int c = begin; c < end; ++c)
      if (!(skipping && skip(first(c)))) lost += contact_lost[c - begin];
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
                                              long, double, const Kokkos::View<DissipationSums>&,
                                              const Kokkos::View<unsigned char*>&);
template void compute_contacts_with_joints<3>(const Particles<3>&, const ContactStore<3>&, const FlatJointStore<3>&,
                                              const CrackBuffer<3>&, const FlatJointLaw&, const ContactLaw&, double,
                                              long, double, const Kokkos::View<DissipationSums>&,
                                              const Kokkos::View<unsigned char*>&);

}  // namespace fjdem
