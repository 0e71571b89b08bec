// The virtual DIC (coupling/dic.hpp): strains of homogeneous fields, S, and the stage check.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "analysis/dic_stages.hpp"
#include "coupling/dic.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

// E = 1/2 (F^T F - I) of x = A X on the face (x, 0, y) in its frame (x lateral, z axial).
Eigen::Vector3d face_strain(const Eigen::Matrix3d& A) {
  Eigen::Matrix<double, 3, 2> F;
  F << A.col(0), A.col(2);
  const Eigen::Matrix2d E = 0.5 * (F.transpose() * F - Eigen::Matrix2d::Identity());
  return {E(0, 0), E(1, 1), E(0, 1)};
}

// A large in-plane deformation of the face: stretch, shear, rotation.
Eigen::Matrix3d in_plane_map() {
  Eigen::Matrix3d A;
  A << 1.01, 0.0, 0.004, 0.0, 1.0, 0.0, -0.003, 0.0, 0.985;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return R * A;
}

}  // namespace

TEST_CASE("the strain variance S of a uniform strain field is zero", "[dic]") {
  const DicSurface grid = planar_dic_grid(0.05, 0.1, 4e-3);
  const Eigen::Matrix3d A = in_plane_map();
  std::vector<Eigen::Vector3d> current;
  for (const auto& X : grid.reference) current.push_back(A * X + Eigen::Vector3d(1e-3, 0.0, -2e-3));
  const Eigen::Vector3d exact = face_strain(A);
  for (DicScalar scalar : {DicScalar::kAxial, DicScalar::kHoop, DicScalar::kMaxShear, DicScalar::kEquivalent}) {
    const DicField f = evaluate_dic(grid, current, scalar);
    // Constant-strain triangles reproduce a homogeneous field: round-off of O(1e-2) strains.
    for (const auto& E : f.nodal_strain) CHECK((E - exact).norm() < 1e-14);
    CHECK(f.mean == Approx(dic_strain_scalar(exact, scalar)).margin(1e-14));
    CHECK(f.deviation < 1e-14);
  }
}

TEST_CASE("S of a known set of values is its sample standard deviation", "[dic]") {
  // mean 5, squared deviations 9 1 1 1 0 0 4 16 = 32, n - 1 = 7.
  CHECK(sample_standard_deviation({2, 4, 4, 4, 5, 5, 7, 9}) == Approx(std::sqrt(32.0 / 7.0)).epsilon(1e-15));
  CHECK(sample_standard_deviation({3.5}) == 0.0);
  // Nodal scalars of a non-uniform field: S is their sample standard deviation.
  const DicSurface grid = planar_dic_grid(0.02, 0.04, 5e-3);
  std::vector<Eigen::Vector3d> current;
  for (const auto& X : grid.reference) current.push_back(X + Eigen::Vector3d(0.0, 0.0, 0.02 * X.z() * X.z() / 0.04));
  const DicField f = evaluate_dic(grid, current, DicScalar::kAxial);
  double mean = 0, sum = 0;
  for (double v : f.scalar) mean += v / f.scalar.size();
  for (double v : f.scalar) sum += (v - mean) * (v - mean);
  REQUIRE(f.deviation > 1e-3);  // the axial strain grows with height
  CHECK(f.deviation == Approx(std::sqrt(sum / (f.scalar.size() - 1))).epsilon(1e-12));
  CHECK(f.mean == Approx(mean).epsilon(1e-12));
}

TEST_CASE("the virtual DIC of a homogeneously deformed particle cloud measures the exact strain", "[dic]") {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> ux(0.0, 0.05), uy(0.0, 0.1);
  std::vector<std::array<double, 3>> x, v;
  for (int i = 0; i < 3000; ++i) {
    x.push_back({ux(rng), uy(rng), 0.0});
    v.push_back({0.0, 0.0, 0.0});
  }
  auto p = testing::make_particles<2>(x, v, 0.4e-3);
  DicConfig config;
  config.scalar = "equivalent";
  config.spacing = 5e-3;
  config.shape = "rectangle";
  config.width = 0.05;
  config.height = 0.1;
  config.mean_radius = 0.4e-3;
  VirtualDic<2> dic(config, nullptr);
  dic.set_reference(p);
  // x' = A x in the plane (the face's (x, z) is the particles' (x, y)).
  const Eigen::Matrix3d A = in_plane_map();
  auto hx = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  for (int i = 0; i < p.count; ++i) {
    const Eigen::Vector3d X(hx(i, 0), 0.0, hx(i, 1));
    const Eigen::Vector3d moved = A * X;
    hx(i, 0) = moved.x();
    hx(i, 1) = moved.z();
  }
  Kokkos::deep_copy(p.x, hx);
  const DicField f = dic.evaluate(p);
  const Eigen::Vector3d exact = face_strain(A);
  // The points follow their windows' weighted centroids, so the field is exactly homogeneous:
  // round-off only.
  for (const auto& E : f.element_strain) CHECK((E - exact).norm() < 1e-12);
  CHECK(f.deviation < 1e-12);
  CHECK(dic.particle_copies() == 2);  // one at the reference, one per evaluation
}

TEST_CASE("the damage stages are reported with S at their ends and its growth rate", "[dic]") {
  CurveAnalysis curve;
  curve.valid = true;
  const double bounds[4] = {0.0, 0.002, 0.005, 0.006};
  for (int s = 0; s < 3; ++s) {
    DamageStage st;
    st.name = "stage " + std::to_string(s + 1);
    st.strain_from = bounds[s];
    st.strain_to = bounds[s + 1];
    curve.stages.push_back(st);
  }
  // S = 1e-4 exp(500 e): exponential growth, constant d ln S / d e.
  std::vector<DicSample> series;
  for (int k = 0; k <= 60; ++k) series.push_back({1e-4 * k, 1e-4 * std::exp(500 * 1e-4 * k)});
  const auto checks = check_stages_against_dic(curve, series);
  REQUIRE(checks.size() == 3);
  for (int s = 0; s < 3; ++s) {
    // Stage bounds fall on samples: exact values, round-off only.
    CHECK(checks[s].deviation_from == Approx(1e-4 * std::exp(500 * bounds[s])).epsilon(1e-12));
    CHECK(checks[s].deviation_to == Approx(1e-4 * std::exp(500 * bounds[s + 1])).epsilon(1e-12));
    CHECK(checks[s].log_growth_rate == Approx(500.0).epsilon(1e-9));
    CHECK(checks[s].sample_to == static_cast<int>(std::lround(bounds[s + 1] / 1e-4)));
  }
}
