// Fabric and contact-force anisotropy (spec: fabric.md), host side: the sums that the device
// reduction (kernels/fabric.hpp) delivers per class of contacts, the tensors and anisotropy
// coefficients made from them, the rose-diagram histograms, the rows of the `fabric` and
// `fabric_rose` tables, and synthetic contact sets drawn from a known density for the tests.
// Formulas, axes and layout: docs/fabric.md.
//
// Axes: the loading axis is the specimen's axial direction, the last coordinate (y in 2D, z in
// 3D; lab/specimen.hpp). The spec's "x" (F11 along the loading axis) is that axis here.
#pragma once
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/fabric_sums.hpp"

namespace fjdem {

// Classes of touching particle-particle contacts. Bonded: a flat joint with at least one intact
// bonded element; unbonded: every other touching contact (unbonded or broken joints in
// compression, linear contacts); all: both.
// What one class of contacts shows. NaN where undefined (no contacts; force and shear
// coefficients when the sum of normal forces is not positive).
struct FabricMeasures {
  double count = 0;
  std::array<double, 3> eigenvalues{};  // of F = (1/N) sum n n (trace 1), descending (2D: 2 used)
  std::array<std::array<double, 3>, 3> eigenvectors{};  // eigenvectors[k] goes with eigenvalues[k]
  double deviatoric = 0;  // q = sqrt(d/(d-1) F'ij F'ij), F' = F - I/d: F1 - F2 in 2D and axisymmetry
  double a = 0;           // contact-density anisotropy
  double b = 0;           // 3D: the one across the loading axis (>= 0); 2D: 0
  double mean_normal_force = 0;     // N, (1/N) sum fn
  double a_force = 0, b_force = 0;  // of H = sum fn n n / sum fn (= a + a_n to first order)
  double a_n = 0, b_n = 0;          // normal-force anisotropy, of the deviator H - F
  double a_t = 0, b_t = 0;          // shear-force anisotropy, of T = (1/N) sum sym(ft n) / mean fn
  // 2D: major principal directions (rad from x, counter-clockwise, in [0, pi)) of F, H, H - F, T;
  // 3D: NaN.
  double theta_a = 0, theta_force = 0, theta_n = 0, theta_t = 0;
};

// Coefficients in the spec's forms (docs/fabric.md), each read from its own tensor, so none
// depends on another tensor's frame. 2D: a = 2 (X1 - X2) from the principal values of X and
// theta its major direction. 3D: a = (15 X11 - 5) / 2 with X11 the component along the loading
// axis, b = 15 (X22 - X33) / 12 with X22 >= X33 the principal values of X's block across the axis
// (b >= 0); the shear tensor T (traceless) has a_t = 5 T11, b_t = 5 (T22 - T33) / 6 in 3D and
// a_t = 2 (T1 - T2) in 2D.
FabricMeasures fabric_measures(const FabricSums& sums, int dimension, int loading_axis);

// Rose diagrams. 2D: `angle_bins` bins of the normal's angle from x over [0, pi) (n and -n are
// one direction). 3D: normals folded onto the hemisphere about the loading axis, theta in
// [0, pi/2] from the axis (`theta_bins` = max(1, bins / 4) bins) times beta in [0, 2 pi) around
// it from the first lateral axis (`angle_bins` = bins). Bin k = theta bin * angle_bins + beta bin.
// Table layouts (docs/output.md).
std::vector<std::string> fabric_columns(int dimension);
std::vector<double> fabric_row(int dimension, long step, double time, double axial_strain,
                               const std::array<FabricMeasures, kFabricClasses>& classes);
std::vector<std::string> fabric_rose_columns(int dimension);
std::vector<std::vector<double>> fabric_rose_rows(const RoseHistogram& rose, long step, double time);

// The run summary's fabric line: a (and b) per class at the start of loading, at the peak and at
// the end.
struct FabricPoint {
  double axial_strain = 0;
  double a[kFabricClasses] = {}, b[kFabricClasses] = {};
};
struct FabricTrace {
  bool enabled = false;
  FabricPoint start, peak, end;
};
FabricPoint fabric_point(double axial_strain, const std::array<FabricMeasures, kFabricClasses>& classes);

// The `fabric` table of a run (columns as fabric_columns) as text: a (3D: and b) of every class and
// the normal-force anisotropy of all contacts, at about `rows` evenly spaced samples of the loading
// stage and its last sample. Printed by `fjdem ae`.
std::string format_fabric_series(const std::map<std::string, std::vector<double>>& table, int dimension, int rows = 12);

// Synthetic contact normals for tests, by rejection sampling from uniform directions.
// 3D: zeta(theta, beta) = (1/4 pi) [1 + (a/4)(3 cos 2 theta + 1) + 3 b sin^2 theta cos 2 beta],
// theta from `loading_axis`, beta from the next axis ((axis + 1) mod 3) towards the one after.
// 2D: E(theta) = (1/2 pi) [1 + a cos 2 (theta - theta_a)], theta from x.
// Throws std::invalid_argument when the density would be negative somewhere.
std::vector<std::array<double, 3>> draw_normals_3d(double a, double b, int count, std::uint64_t seed,
                                                   int loading_axis = 2);
std::vector<std::array<double, 3>> draw_normals_2d(double a, double theta_a, int count, std::uint64_t seed);

}  // namespace fjdem
