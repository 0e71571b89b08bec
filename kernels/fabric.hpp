// Fabric and contact-force sums over the touching particle-particle contacts (spec: fabric.md),
// per class: bonded (a flat joint with at least one intact bonded element) and unbonded (every
// other touching contact); "all" is their sum, formed on the host. The host turns the sums into
// tensors and coefficients (analysis/fabric.hpp).
//
// Reproducibility: fabric is output only and never feeds back into the dynamics, but its sums
// are still made in a fixed order, like the wall forces (kernels/walls.hpp): one thread sums each
// block of kFabricBlock contacts in contact order into its own row, the host adds the rows in
// block order. The arithmetic is the same on every backend and thread count, so Serial and
// OpenMP give bit-identical fabric rows for bit-identical states (a plain parallel_reduce would
// differ in the last bits with the thread count). On a GPU one thread per block is slow but runs
// only at time-series samples and frames.
#pragma once
#include <Kokkos_Core.hpp>
#include <array>
#include <vector>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/fabric_sums.hpp"
#include "core/particles.hpp"
#include "kernels/flat_joint.hpp"

namespace fjdem {

// What one contact shows: n from the first centre to the second, fn = f . n of the force on the
// second particle (> 0 compression), ft = f - fn n.
template <int Dim>
struct FabricSample {
  Vec<Dim> normal;
  double normal_force;
  Vec<Dim> shear_force;
};

template <int Dim>
KOKKOS_INLINE_FUNCTION FabricSample<Dim> fabric_sample(const Vec<Dim>& xa, const Vec<Dim>& xb,
                                                       const Vec<Dim>& force_on_b) {
  FabricSample<Dim> s;
  const Vec<Dim> d = xb - xa;
  const double length = norm(d);
  s.normal = length > 0.0 ? (1.0 / length) * d : Vec<Dim>::zero();
  s.normal_force = dot(force_on_b, s.normal);
  s.shear_force = force_on_b - s.normal_force * s.normal;
  return s;
}

// Rose bin of a normal (core/fabric_sums.hpp, RoseHistogram): 2D angle from x folded onto [0, pi);
// 3D folded onto the hemisphere about the loading axis, theta bin * angle_bins + beta bin.
template <int Dim>
KOKKOS_INLINE_FUNCTION int rose_bin(const Vec<Dim>& n, int angle_bins, int theta_bins, int loading_axis) {
  if constexpr (Dim == 2) {
    double angle = compat::atan2(n[1], n[0]);
    if (angle < 0.0) angle += kPi;
    return compat::clamp(static_cast<int>(angle / (kPi / angle_bins)), 0, angle_bins - 1);
  } else {
    const double sign = n[loading_axis] < 0.0 ? -1.0 : 1.0;
    const double along = sign * n[loading_axis];
    // + 0.0 turns -0 into +0, so that an axial normal gets beta = atan2(+0, +0) = 0, not pi.
    const double p = sign * n[(loading_axis + 1) % 3] + 0.0, q = sign * n[(loading_axis + 2) % 3] + 0.0;
    const double theta = compat::atan2(compat::sqrt(p * p + q * q), along);  // in [0, pi/2]
    double beta = compat::atan2(q, p);
    if (beta < 0.0) beta += 2.0 * kPi;
    const int t = compat::clamp(static_cast<int>(theta / (0.5 * kPi / theta_bins)), 0, theta_bins - 1);
    const int b = compat::clamp(static_cast<int>(beta / (2.0 * kPi / angle_bins)), 0, angle_bins - 1);
    return t * angle_bins + b;
  }
}

// Columns of one block row of the tensor sums: per class (bonded, unbonded) the count, the
// symmetric tensors sum n n, sum fn n n, sum sym(ft n) (components 00, 11, (22), 01, (02, 12)),
// and sum fn.
template <int Dim>
struct FabricLayout {
  static constexpr int kSym = Dim * (Dim + 1) / 2;
  static constexpr int kCount = 0, kNormalNormal = 1, kForceNormal = 1 + kSym, kShearNormal = 1 + 2 * kSym,
                       kNormalForce = 1 + 3 * kSym;
  static constexpr int kPerClass = 2 + 3 * kSym;
  static constexpr int kColumns = 2 * kPerClass;
  KOKKOS_INLINE_FUNCTION static int row_of(int k) { return k < Dim ? k : (Dim == 2 ? 0 : (k < 5 ? 0 : 1)); }
  KOKKOS_INLINE_FUNCTION static int column_of(int k) { return k < Dim ? k : (Dim == 2 ? 1 : (k == 3 ? 1 : 2)); }
};

using FabricBlockSums = Kokkos::View<double**, Kokkos::LayoutRight>;
constexpr int kFabricBlock = 1024;

// The contact data the fabric reads, and the class of each contact.
template <int Dim>
struct FabricInputs {
  typename Particles<Dim>::Vectors x;
  Kokkos::View<int*> first, second, touching;
  typename ContactStore<Dim>::Vectors force;
  Kokkos::View<int*> is_joint;
  Kokkos::View<int**> state;
  int joints = 0;  // rows of is_joint (0: no flat joints)

  // kBondedContacts, kUnbondedContacts, or -1 for a contact that does not touch.
  KOKKOS_INLINE_FUNCTION int contact_class(int c) const {
    if (!touching(c)) return -1;
    if (c < joints && is_joint(c))
      for (int e = 0; e < static_cast<int>(state.extent(1)); ++e)
        if (state(c, e) == kBonded) return kBondedContacts;
    return kUnbondedContacts;
  }
  KOKKOS_INLINE_FUNCTION FabricSample<Dim> sample(int c) const {
    return fabric_sample<Dim>(load<Dim>(x, first(c)), load<Dim>(x, second(c)), load<Dim>(force, c));
  }
};

template <int Dim>
struct FabricTensorContribution {
  FabricInputs<Dim> in;
  KOKKOS_INLINE_FUNCTION void operator()(int c, int b, const FabricBlockSums& rows) const {
    using L = FabricLayout<Dim>;
    const int cls = in.contact_class(c);
    if (cls < 0) return;
    const FabricSample<Dim> s = in.sample(c);
    const int base = cls * L::kPerClass;
    rows(b, base + L::kCount) += 1.0;
    for (int k = 0; k < L::kSym; ++k) {
      const int i = L::row_of(k), j = L::column_of(k);
      const double nn = s.normal[i] * s.normal[j];
      rows(b, base + L::kNormalNormal + k) += nn;
      rows(b, base + L::kForceNormal + k) += s.normal_force * nn;
      rows(b, base + L::kShearNormal + k) += 0.5 * (s.shear_force[i] * s.normal[j] + s.shear_force[j] * s.normal[i]);
    }
    rows(b, base + L::kNormalForce) += s.normal_force;
  }
};

// Rose block rows: column (class * bins + bin) * 2 + 0 count, + 1 sum fn.
template <int Dim>
struct FabricRoseContribution {
  FabricInputs<Dim> in;
  int angle_bins, theta_bins, loading_axis;
  KOKKOS_INLINE_FUNCTION void operator()(int c, int b, const FabricBlockSums& rows) const {
    const int cls = in.contact_class(c);
    if (cls < 0) return;
    const FabricSample<Dim> s = in.sample(c);
    const int column = 2 * (cls * angle_bins * theta_bins + rose_bin<Dim>(s.normal, angle_bins, theta_bins, loading_axis));
    rows(b, column) += 1.0;
    rows(b, column + 1) += s.normal_force;
  }
};

// The fabric probe of a run: exists only when the scene asks for fabric (it owns the scratch).
template <int Dim>
class ContactFabric {
 public:
  ContactFabric(int rose_bins, int loading_axis) : rose_bins_(rose_bins), loading_axis_(loading_axis) {}

  std::array<FabricSums, kFabricClasses> sums(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                              const FlatJointStore<Dim>& j);

  RoseHistogram rose(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& j);

  int loading_axis() const { return loading_axis_; }

 private:
  static FabricInputs<Dim> inputs(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& j);

  int rose_bins_, loading_axis_;
  FabricBlockSums tensor_blocks_, rose_blocks_;
};

extern template class ContactFabric<2>;
extern template class ContactFabric<3>;

}  // namespace fjdem
