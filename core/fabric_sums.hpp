// The plain sums the fabric kernel (kernels/fabric.hpp) delivers and the host measures
// (analysis/fabric.hpp) read: per class of contacts, sum n n, sum fn n n, sum sym(ft n), and the
// rose histogram. No Kokkos here.
#pragma once
#include <vector>

namespace fjdem {

enum FabricClass : int { kBondedContacts = 0, kUnbondedContacts = 1, kAllContacts = 2 };
constexpr int kFabricClasses = 3;

// Sums over the contacts of one class. Tensors are full 3 x 3 (2D fills the upper-left 2 x 2).
// n: unit normal from the first particle's centre to the second's; fn = f . n of the force on
// the second particle (> 0 in compression, < 0 for a bond in tension); ft = f - fn n.
struct FabricSums {
  double count = 0;
  double normal_normal[3][3] = {};  // sum n_i n_j
  double force_normal[3][3] = {};   // sum fn n_i n_j, N
  double shear_normal[3][3] = {};   // sum (ft_i n_j + ft_j n_i) / 2, N
  double normal_force = 0;          // sum fn, N
  inline FabricSums& operator+=(const FabricSums& other);
};

// The host formula: adds one contact (n unit, fn and ft as above; 2D ignores the third entries).

struct RoseHistogram {
  int dimension = 2;
  int angle_bins = 36, theta_bins = 1;
  std::vector<double> count[kFabricClasses];         // contacts per bin
  std::vector<double> normal_force_sum[kFabricClasses];  // sum fn per bin, N
  int bins() const { return angle_bins * theta_bins; }
};
inline int rose_theta_bins(int dimension, int rose_bins) {
  return dimension == 2 ? 1 : (rose_bins / 4 > 1 ? rose_bins / 4 : 1);
}

// "bonded", "unbonded", "all".
inline const char* fabric_class_name(int fabric_class) {
  static const char* const names[kFabricClasses] = {"bonded", "unbonded", "all"};
  return names[fabric_class];
}

inline FabricSums& FabricSums::operator+=(const FabricSums& o) {
  count += o.count;
  normal_force += o.normal_force;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      normal_normal[i][j] += o.normal_normal[i][j];
      force_normal[i][j] += o.force_normal[i][j];
      shear_normal[i][j] += o.shear_normal[i][j];
    }
  return *this;
}

inline void add_contact(FabricSums& s, int dimension, const double n[3], double fn, const double ft[3]) {
  s.count += 1.0;
  s.normal_force += fn;
  for (int i = 0; i < dimension; ++i)
    for (int j = 0; j < dimension; ++j) {
      s.normal_normal[i][j] += n[i] * n[j];
      s.force_normal[i][j] += fn * n[i] * n[j];
      s.shear_normal[i][j] += 0.5 * (ft[i] * n[j] + ft[j] * n[i]);
    }
}

inline RoseHistogram empty_rose(int dimension, int rose_bins) {
  RoseHistogram r;
  r.dimension = dimension;
  r.angle_bins = rose_bins;
  r.theta_bins = rose_theta_bins(dimension, rose_bins);
  for (int c = 0; c < kFabricClasses; ++c) {
    r.count[c].assign(r.bins(), 0.0);
    r.normal_force_sum[c].assign(r.bins(), 0.0);
  }
  return r;
}

}  // namespace fjdem
