// The fabric launches (declared, with their contracts, in kernels/fabric.hpp), compiled once for
// Dim = 2 and 3.
#include "kernels/fabric.hpp"
#include "core/transfer.hpp"

#include <string>
#include <vector>

namespace fjdem {

namespace {

// Sums add(c, block, rows) over contacts in fixed blocks (see the top of kernels/fabric.hpp);
// returns the column sums on the host. `scratch` grows with the contact list.
template <class Contribution>
std::vector<double> sum_in_fixed_blocks(const char* label, int contacts, int columns, FabricBlockSums& scratch,
                                        const Contribution& add) {
  const int blocks = (contacts + kFabricBlock - 1) / kFabricBlock;
  if (static_cast<int>(scratch.extent(0)) < blocks || static_cast<int>(scratch.extent(1)) != columns)
    scratch = FabricBlockSums(std::string(label), blocks + blocks / 4 + 1, columns);
  auto rows = scratch;
  Kokkos::parallel_for(label, blocks, KOKKOS_LAMBDA(int b) {
    for (int k = 0; k < columns; ++k) rows(b, k) = 0.0;
    const int end = compat::min(contacts, (b + 1) * kFabricBlock);
    for (int c = b * kFabricBlock; c < end; ++c) add(c, b, rows);
  });
  auto host = Kokkos::create_mirror_view(rows);
  copy_to_host(host, rows);  // the one device->host copy of a fabric sum
  std::vector<double> sums(columns, 0.0);
  for (int b = 0; b < blocks; ++b)
    for (int k = 0; k < columns; ++k) sums[k] += host(b, k);
  return sums;
}

}  // namespace

template <int Dim>
std::array<FabricSums, kFabricClasses> ContactFabric<Dim>::sums(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                                                const FlatJointStore<Dim>& j) {
  using L = FabricLayout<Dim>;
  const auto column = sum_in_fixed_blocks("fabric_sums", s.count, L::kColumns, tensor_blocks_,
                                          FabricTensorContribution<Dim>{inputs(p, s, j)});
  std::array<FabricSums, kFabricClasses> out{};
  for (int cls : {kBondedContacts, kUnbondedContacts}) {
    const double* v = &column[cls * L::kPerClass];
    FabricSums& f = out[cls];
    f.count = v[L::kCount];
    f.normal_force = v[L::kNormalForce];
    for (int k = 0; k < L::kSym; ++k) {
      const int i = L::row_of(k), jj = L::column_of(k);
      f.normal_normal[i][jj] = f.normal_normal[jj][i] = v[L::kNormalNormal + k];
      f.force_normal[i][jj] = f.force_normal[jj][i] = v[L::kForceNormal + k];
      f.shear_normal[i][jj] = f.shear_normal[jj][i] = v[L::kShearNormal + k];
    }
  }
  out[kAllContacts] = out[kBondedContacts];
  out[kAllContacts] += out[kUnbondedContacts];
  return out;
}

template <int Dim>
RoseHistogram ContactFabric<Dim>::rose(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                       const FlatJointStore<Dim>& j) {
  RoseHistogram r = empty_rose(Dim, rose_bins_);
  const int bins = r.bins();
  const auto column = sum_in_fixed_blocks(
      "fabric_rose", s.count, 4 * bins, rose_blocks_,
      FabricRoseContribution<Dim>{inputs(p, s, j), r.angle_bins, r.theta_bins, loading_axis_});
  for (int k = 0; k < bins; ++k)
    for (int cls : {kBondedContacts, kUnbondedContacts}) {
      r.count[cls][k] = column[2 * (cls * bins + k)];
      r.normal_force_sum[cls][k] = column[2 * (cls * bins + k) + 1];
      r.count[kAllContacts][k] += r.count[cls][k];
      r.normal_force_sum[kAllContacts][k] += r.normal_force_sum[cls][k];
    }
  return r;
}

template <int Dim>
FabricInputs<Dim> ContactFabric<Dim>::inputs(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                             const FlatJointStore<Dim>& j) {
  FabricInputs<Dim> in;
  in.x = p.x;
  in.first = s.first;
  in.second = s.second;
  in.touching = s.touching;
  in.force = s.force_on_second;
  in.is_joint = j.is_joint;
  in.state = j.state;
  in.joints = static_cast<int>(j.is_joint.extent(0));
  return in;
}

template class ContactFabric<2>;
template class ContactFabric<3>;

}  // namespace fjdem
