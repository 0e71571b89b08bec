#include "analysis/fabric.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>

namespace fjdem {
namespace {

constexpr double kPiHere = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

using Tensor = std::array<std::array<double, 3>, 3>;

Tensor scaled(const double sums[3][3], double factor) {
  Tensor t{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t[i][j] = sums[i][j] * factor;
  return t;
}

// Principal values of the 2 x 2 block of t on axes p, q: their difference (>= 0) and the
// major direction's angle from p towards q, in [0, pi).
struct BlockPrincipal {
  double difference, angle;
};
BlockPrincipal block_principal(const Tensor& t, int p, int q) {
  const double half_gap = 0.5 * (t[p][p] - t[q][q]);
  double angle = 0.5 * std::atan2(t[p][q], half_gap);
  if (angle < 0.0) angle += kPiHere;
  return {2.0 * std::hypot(half_gap, t[p][q]), angle >= kPiHere ? angle - kPiHere : angle};
}

// spec: fabric.md. The density-type coefficients of a tensor X of trace 1 (F, H) or 0 (H - F):
// the factors are those of a trace-1 tensor, whose isotropic part the axial one removes.
struct Coefficients {
  double a, b, theta;
};
Coefficients density_coefficients(const Tensor& x, double trace, int dimension, int axis) {
  if (dimension == 2) {
    const BlockPrincipal p = block_principal(x, 0, 1);
    return {2.0 * p.difference, 0.0, p.angle};
  }
  const BlockPrincipal across = block_principal(x, (axis + 1) % 3, (axis + 2) % 3);
  return {7.5 * (x[axis][axis] - trace / 3.0), 15.0 * across.difference / 12.0, kNaN};
}

// The traceless shear tensor T = (1/N) sum sym(ft n) / mean fn of the tangential-force density
// f_t(n) = mean fn [A n - (n.A.n) n], with A = a_t diag(1, -1) (2D) or a_t diag(1, -1/2, -1/2) +
// 3 b_t diag(0, 1, -1) (3D): T = A / 4 in 2D and A / 5 in 3D (docs/fabric.md).
Coefficients shear_coefficients(const Tensor& t, int dimension, int axis) {
  if (dimension == 2) {
    const BlockPrincipal p = block_principal(t, 0, 1);
    return {2.0 * p.difference, 0.0, p.angle};
  }
  const BlockPrincipal across = block_principal(t, (axis + 1) % 3, (axis + 2) % 3);
  return {5.0 * t[axis][axis], 5.0 * across.difference / 6.0, kNaN};
}

Tensor difference(const Tensor& x, const Tensor& y) {
  Tensor d{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) d[i][j] = x[i][j] - y[i][j];
  return d;
}

// Eigenvalues descending; each eigenvector with its largest component positive (a fixed sign).
void principal(const Tensor& t, int dimension, FabricMeasures& m) {
  Eigen::Matrix3d mat = Eigen::Matrix3d::Zero();
  for (int i = 0; i < dimension; ++i)
    for (int j = 0; j < dimension; ++j) mat(i, j) = t[i][j];
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(mat.topLeftCorner(dimension, dimension));
  m.eigenvalues = {0.0, 0.0, 0.0};
  m.eigenvectors = {};
  for (int k = 0; k < dimension; ++k) {
    const int src = dimension - 1 - k;  // Eigen sorts ascending
    m.eigenvalues[k] = solver.eigenvalues()(src);
    Eigen::VectorXd v = solver.eigenvectors().col(src);
    int biggest = 0;
    for (int i = 1; i < dimension; ++i)
      if (std::fabs(v(i)) > std::fabs(v(biggest))) biggest = i;
    if (v(biggest) < 0) v = -v;
    for (int i = 0; i < dimension; ++i) m.eigenvectors[k][i] = v(i);
  }
}

FabricMeasures undefined_measures(double count) {
  FabricMeasures m;
  m.count = count;
  m.eigenvalues = {kNaN, kNaN, kNaN};
  for (auto& v : m.eigenvectors) v = {kNaN, kNaN, kNaN};
  m.deviatoric = m.a = m.b = m.mean_normal_force = kNaN;
  m.a_force = m.b_force = m.a_n = m.b_n = m.a_t = m.b_t = kNaN;
  m.theta_a = m.theta_force = m.theta_n = m.theta_t = kNaN;
  return m;
}

double uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

}  // namespace

FabricMeasures fabric_measures(const FabricSums& s, int dimension, int loading_axis) {
  if (!(s.count > 0)) return undefined_measures(s.count);
  FabricMeasures m;
  m.count = s.count;
  const Tensor fabric = scaled(s.normal_normal, 1.0 / s.count);
  principal(fabric, dimension, m);
  double deviator_squared = 0.0;
  for (int i = 0; i < dimension; ++i)
    for (int j = 0; j < dimension; ++j) {
      const double d = fabric[i][j] - (i == j ? 1.0 / dimension : 0.0);
      deviator_squared += d * d;
    }
  m.deviatoric = std::sqrt(dimension / (dimension - 1.0) * deviator_squared);
  const Coefficients f = density_coefficients(fabric, 1.0, dimension, loading_axis);
  m.a = f.a;
  m.b = f.b;
  m.theta_a = f.theta;

  m.mean_normal_force = s.normal_force / s.count;
  m.a_force = m.b_force = m.a_n = m.b_n = m.a_t = m.b_t = kNaN;
  m.theta_force = m.theta_n = m.theta_t = kNaN;
  if (!(s.normal_force > 0.0)) return m;
  const Tensor force = scaled(s.force_normal, 1.0 / s.normal_force);
  const Coefficients h = density_coefficients(force, 1.0, dimension, loading_axis);
  const Coefficients n = density_coefficients(difference(force, fabric), 0.0, dimension, loading_axis);
  const Coefficients t = shear_coefficients(scaled(s.shear_normal, 1.0 / s.normal_force), dimension, loading_axis);
  m.a_force = h.a;
  m.b_force = h.b;
  m.theta_force = h.theta;
  m.a_n = n.a;
  m.b_n = n.b;
  m.theta_n = n.theta;
  m.a_t = t.a;
  m.b_t = t.b;
  m.theta_t = t.theta;
  return m;
}

std::vector<std::string> fabric_columns(int dimension) {
  static const char* const axes = "xyz";
  std::vector<std::string> columns = {"step", "time", "axial_strain"};
  for (int c = 0; c < kFabricClasses; ++c) {
    const std::string p = std::string(fabric_class_name(c)) + "_";
    columns.push_back(p + "count");
    for (int k = 0; k < dimension; ++k) columns.push_back(p + "F" + std::to_string(k + 1));
    for (int k = 0; k < dimension; ++k)
      for (int i = 0; i < dimension; ++i) columns.push_back(p + "e" + std::to_string(k + 1) + "_" + axes[i]);
    columns.push_back(p + "deviatoric");
    columns.push_back(p + "a");
    columns.push_back(dimension == 2 ? p + "theta_a" : p + "b");
    columns.push_back(p + "mean_fn");
    for (const char* tensor : {"force", "n", "t"}) {
      columns.push_back(p + "a_" + tensor);
      columns.push_back(p + (dimension == 2 ? "theta_" : "b_") + tensor);
    }
  }
  return columns;
}

std::vector<double> fabric_row(int dimension, long step, double time, double axial_strain,
                               const std::array<FabricMeasures, kFabricClasses>& classes) {
  std::vector<double> row = {static_cast<double>(step), time, axial_strain};
  for (const FabricMeasures& m : classes) {
    row.push_back(m.count);
    for (int k = 0; k < dimension; ++k) row.push_back(m.eigenvalues[k]);
    for (int k = 0; k < dimension; ++k)
      for (int i = 0; i < dimension; ++i) row.push_back(m.eigenvectors[k][i]);
    row.push_back(m.deviatoric);
    row.push_back(m.a);
    row.push_back(dimension == 2 ? m.theta_a : m.b);
    row.push_back(m.mean_normal_force);
    const double pairs[3][3] = {{m.a_force, m.b_force, m.theta_force}, {m.a_n, m.b_n, m.theta_n}, {m.a_t, m.b_t, m.theta_t}};
    for (const auto& abt : pairs) {
      row.push_back(abt[0]);
      row.push_back(dimension == 2 ? abt[2] : abt[1]);
    }
  }
  return row;
}

std::vector<std::string> fabric_rose_columns(int dimension) {
  std::vector<std::string> columns = {"step", "time", "bin"};
  if (dimension == 2) {
    columns.insert(columns.end(), {"angle_lo", "angle_hi"});
  } else {
    columns.insert(columns.end(), {"theta_lo", "theta_hi", "beta_lo", "beta_hi"});
  }
  for (int c = 0; c < kFabricClasses; ++c) {
    columns.push_back(std::string(fabric_class_name(c)) + "_count");
    columns.push_back(std::string(fabric_class_name(c)) + "_mean_fn");
  }
  return columns;
}

std::vector<std::vector<double>> fabric_rose_rows(const RoseHistogram& rose, long step, double time) {
  std::vector<std::vector<double>> rows;
  const double angle_width = (rose.dimension == 2 ? kPiHere : 2.0 * kPiHere) / rose.angle_bins;
  const double theta_width = 0.5 * kPiHere / rose.theta_bins;
  for (int k = 0; k < rose.bins(); ++k) {
    std::vector<double> row = {static_cast<double>(step), time, static_cast<double>(k)};
    const int t = k / rose.angle_bins, beta = k % rose.angle_bins;
    if (rose.dimension == 3) row.insert(row.end(), {t * theta_width, (t + 1) * theta_width});
    row.insert(row.end(), {beta * angle_width, (beta + 1) * angle_width});
    for (int c = 0; c < kFabricClasses; ++c) {
      const double n = rose.count[c][k];
      row.push_back(n);
      row.push_back(n > 0 ? rose.normal_force_sum[c][k] / n : kNaN);
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

FabricPoint fabric_point(double axial_strain, const std::array<FabricMeasures, kFabricClasses>& classes) {
  FabricPoint p;
  p.axial_strain = axial_strain;
  for (int c = 0; c < kFabricClasses; ++c) {
    p.a[c] = classes[c].a;
    p.b[c] = classes[c].b;
  }
  return p;
}

std::vector<std::array<double, 3>> draw_normals_3d(double a, double b, int count, std::uint64_t seed,
                                                   int loading_axis) {
  // The density is linear in sin^2 theta for each beta: its least values are at the axis
  // (1 + a) and across it where cos 2 beta = -sign(b) (1 - a/2 - 3|b|).
  if (1.0 + a < 0.0 || 1.0 - 0.5 * a - 3.0 * std::fabs(b) < 0.0)
    throw std::invalid_argument("draw_normals_3d: the density is negative somewhere for these a, b");
  const double ceiling = 1.0 + std::fabs(a) + 3.0 * std::fabs(b);  // >= the density everywhere
  const int p = (loading_axis + 1) % 3, q = (loading_axis + 2) % 3;
  std::mt19937_64 rng(seed);
  std::vector<std::array<double, 3>> normals;
  normals.reserve(count);
  while (static_cast<int>(normals.size()) < count) {
    const double cos_theta = 2.0 * uniform(rng) - 1.0;  // uniform on the sphere
    const double beta = 2.0 * kPiHere * uniform(rng);
    const double sin2 = 1.0 - cos_theta * cos_theta;
    const double cos_2theta = 2.0 * cos_theta * cos_theta - 1.0;
    const double density = 1.0 + 0.25 * a * (3.0 * cos_2theta + 1.0) + 3.0 * b * sin2 * std::cos(2.0 * beta);
    if (uniform(rng) * ceiling >= density) continue;
    std::array<double, 3> n{0.0, 0.0, 0.0};
    const double sin_theta = std::sqrt(std::max(0.0, sin2));
    n[loading_axis] = cos_theta;
    n[p] = sin_theta * std::cos(beta);
    n[q] = sin_theta * std::sin(beta);
    normals.push_back(n);
  }
  return normals;
}

std::vector<std::array<double, 3>> draw_normals_2d(double a, double theta_a, int count, std::uint64_t seed) {
  if (std::fabs(a) > 1.0) throw std::invalid_argument("draw_normals_2d: |a| > 1 makes the density negative");
  std::mt19937_64 rng(seed);
  std::vector<std::array<double, 3>> normals;
  normals.reserve(count);
  while (static_cast<int>(normals.size()) < count) {
    const double theta = 2.0 * kPiHere * uniform(rng);
    const double density = 1.0 + a * std::cos(2.0 * (theta - theta_a));
    if (uniform(rng) * (1.0 + std::fabs(a)) >= density) continue;
    normals.push_back({std::cos(theta), std::sin(theta), 0.0});
  }
  return normals;
}

std::string format_fabric_series(const std::map<std::string, std::vector<double>>& table, int dimension, int rows) {
  const auto& strain = table.at("axial_strain");
  std::vector<size_t> loading;  // samples of the loading stage (axial strain is NaN before it)
  for (size_t i = 0; i < strain.size(); ++i)
    if (std::isfinite(strain[i])) loading.push_back(i);
  if (loading.empty()) return "fabric: no samples in the loading stage\n";
  std::vector<size_t> shown;
  const size_t stride = std::max<size_t>(1, loading.size() / static_cast<size_t>(std::max(rows, 1)));
  for (size_t k = 0; k < loading.size(); k += stride) shown.push_back(loading[k]);
  if (shown.back() != loading.back()) shown.push_back(loading.back());

  const char* classes[] = {"all", "bonded", "unbonded"};
  std::string out = dimension == 2 ? "fabric through the loading stage (a: contact normals, a_f: normal force, all contacts):\n"
                                     "  axial strain   a all  a bonded  a unbonded     a_f\n"
                                   : "fabric through the loading stage (a, b: contact normals; a_f: normal force, all contacts):\n"
                                     "  axial strain   a all   b all  a bonded  b bonded  a unbonded  b unbonded     a_f\n";
  char line[160];
  for (size_t i : shown) {
    std::string row;
    std::snprintf(line, sizeof line, "  %12.5g", strain[i]);
    row += line;
    for (const char* c : classes) {
      const std::string prefix = std::string(c) + "_";
      std::snprintf(line, sizeof line, " %9.4f", table.at(prefix + "a")[i]);
      row += line;
      if (dimension == 3) {
        std::snprintf(line, sizeof line, " %7.4f", table.at(prefix + "b")[i]);
        row += line;
      }
    }
    std::snprintf(line, sizeof line, " %8.4f\n", table.at("all_a_force")[i]);
    out += row + line;
  }
  return out;
}

}  // namespace fjdem
