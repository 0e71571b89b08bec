// The FEM membrane alone (coupling/membrane.hpp): patch tests, rigid motion, the pressurised
// cylinder. spec: membrane-and-dic.md, What must be tested.
#include <catch2/catch.hpp>

#include <cmath>

#include "coupling/membrane.hpp"

using namespace fjdem;

namespace {

MembraneMaterial rubber() {
  MembraneMaterial m;
  m.thickness = 0.5e-3;
  m.modulus = 1.5e6;
  m.poisson = 0.45;
  m.density = 1100.0;
  return m;
}

// Green-Lagrange strain of a homogeneous map x = A X on a patch in the x-y plane, whose element
// frame is (x, y): E = 1/2 (F^T F - I) with F the first two columns of A.
Eigen::Matrix2d patch_strain(const Eigen::Matrix3d& A) {
  const Eigen::Matrix<double, 3, 2> F = A.leftCols<2>();
  return 0.5 * (F.transpose() * F - Eigen::Matrix2d::Identity());
}

}  // namespace

TEST_CASE("a uniform stretch of a membrane patch gives its exact Green-Lagrange strain in every element",
          "[membrane]") {
  const auto mesh = flat_membrane_patch({0, 0, 0}, {0.02, 0, 0}, {0, 0.03, 0}, 4, 5);
  Membrane<3> membrane(mesh, rubber());
  // A large homogeneous deformation with stretch, shear and out-of-plane tilt.
  Eigen::Matrix3d A;
  A << 1.3, 0.2, 0.0, -0.1, 0.8, 0.0, 0.25, 0.1, 1.0;
  membrane.x() = A * mesh.reference;
  const Eigen::Matrix2d E = patch_strain(A);
  for (int e = 0; e < membrane.element_count(); ++e) {
    const Eigen::Vector3d strain = membrane.element_strain(e);
    // Constant-strain elements reproduce a homogeneous field exactly: round-off only.
    CHECK(strain(0) == Approx(E(0, 0)).margin(1e-13));
    CHECK(strain(1) == Approx(E(1, 1)).margin(1e-13));
    CHECK(strain(2) == Approx(E(0, 1)).margin(1e-13));
  }
  // A uniform stress is in equilibrium at every interior node.
  Membrane<3>::Points f;
  membrane.forces(f);
  double largest = 0.0, interior = 0.0;
  for (int a = 0; a < membrane.node_count(); ++a) {
    largest = std::max(largest, f.col(a).norm());
    if (mesh.fixed[a] == 0) interior = std::max(interior, f.col(a).norm());
  }
  REQUIRE(largest > 0.0);
  CHECK(interior < 1e-12 * largest);  // round-off of sums of O(largest) terms
}

TEST_CASE("the cylinder mesh stretched radially and axially has exact hoop and axial strains", "[membrane]") {
  const auto mesh = lateral_membrane_mesh<3>("cylinder", 0.05, 0.05, 0.1, 5e-3);
  Membrane<3> membrane(mesh, rubber());
  const double hoop = 1.02, axial = 0.97;
  for (int a = 0; a < membrane.node_count(); ++a) {
    const Eigen::Vector3d X = mesh.reference.col(a);
    membrane.x().col(a) << 0.025 + hoop * (X(0) - 0.025), 0.025 + hoop * (X(1) - 0.025), axial * X(2);
  }
  for (int e = 0; e < membrane.element_count(); ++e) {
    const Eigen::Vector3d strain = membrane.element_strain(e);
    // e1 is the hoop direction, e2 the axis: round-off only.
    CHECK(strain(0) == Approx(0.5 * (hoop * hoop - 1)).margin(1e-12));
    CHECK(strain(1) == Approx(0.5 * (axial * axial - 1)).margin(1e-12));
    CHECK(strain(2) == Approx(0.0).margin(1e-12));
  }
}

TEST_CASE("a rigid rotation of the membrane gives zero strain and zero internal force", "[membrane]") {
  for (const char* shape : {"cylinder", "prism"}) {
    INFO(shape);
    const auto mesh = lateral_membrane_mesh<3>(shape, 0.05, 0.04, 0.1, 6e-3);
    Membrane<3> membrane(mesh, rubber());
    const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
    membrane.x() = (R * mesh.reference).colwise() + Eigen::Vector3d(0.01, -0.02, 0.03);
    Membrane<3>::Points f;
    const double energy = membrane.forces(f);
    // The scale of an internal force: E tm h x a 1 % strain.
    const double scale = 1.5e6 * 0.5e-3 * 6e-3 * 0.01;
    for (int e = 0; e < membrane.element_count(); ++e) CHECK(membrane.element_strain(e).norm() < 1e-13);
    CHECK(f.cwiseAbs().maxCoeff() < 1e-10 * scale);
    CHECK(std::fabs(energy) < 1e-20);
  }
  // 2D: the bar chains turned by 40 degrees.
  const auto mesh = lateral_membrane_mesh<2>("rectangle", 0.05, 0, 0.1, 5e-3);
  Membrane<2> membrane(mesh, rubber());
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(0.7).toRotationMatrix();
  membrane.x() = R * mesh.reference;
  Membrane<2>::Points f;
  membrane.forces(f);
  CHECK(f.cwiseAbs().maxCoeff() < 1e-10 * 1.5e6 * 0.5e-3 * 0.01);  // as above, per unit thickness
}

TEST_CASE("a pressurised cylindrical membrane carries the hoop stress p r / tm", "[membrane]") {
  auto mesh = lateral_membrane_mesh<3>("cylinder", 0.05, 0.05, 0.05, 6e-3);
  // Rings free radially, held axially: the thin-walled cylinder with closed, fixed ends.
  for (int a = 0; a < mesh.nodes(); ++a)
    if (mesh.ring[a] != kFreeNode) mesh.fixed[a] = 4;
  auto material = rubber();
  Membrane<3> membrane(mesh, material);
  const double p = 2e3;  // inside pressure (negative confining pressure): hoop strain ~ 1e-3
  membrane.set_pressure(-p);
  const double r = 0.025;  // the facets touch this circle (the nodes sit at r / cos(pi / n))
  // Critical damping of the breathing mode, omega = c / r.
  const double c = std::sqrt(material.modulus / (material.density * (1 - material.poisson * material.poisson)));
  membrane.set_damping_coefficient(2.0 * c / r);
  const long steps = membrane.relax(Membrane<3>::Points::Zero(3, mesh.nodes()), 1e-8, 200000);
  REQUIRE(steps < 200000);
  // Equilibrium of the regular polygon under the follower pressure gives the hoop membrane force
  // p x its apothem on the current geometry, i.e. S11 tm = p r with r the reference apothem (the
  // circle the facets touch): exact up to the relaxation tolerance.
  for (int e = 0; e < membrane.element_count(); ++e) {
    const Eigen::Vector3d S = membrane.element_stress(e);
    CHECK(S(0) * material.thickness == Approx(p * r).epsilon(1e-5));
    // Held ends: no axial strain, so S22 = nu S11 (plane stress).
    CHECK(S(1) == Approx(material.poisson * S(0)).epsilon(1e-4));
  }
}
