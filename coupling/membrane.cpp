#include "coupling/membrane.hpp"

#include <algorithm>
#include <cmath>

#include "core/state_archive.hpp"
#include "core/errors.hpp"

namespace fjdem {

namespace {

constexpr double kPi = 3.14159265358979323846;
// Fraction of the stable step used per substep: central differences are stable to 2/omega_max,
// the altitude estimate of omega_max is not a bound, so keep a margin.
constexpr double kSubstepSafety = 0.5;

int divisions(double length, double edge_length, int at_least) {
  return std::max(at_least, static_cast<int>(std::lround(length / edge_length)));
}

// Rows of `around` nodes on a closed loop (3D) at heights 0 .. height; quads split in two
// triangles oriented by (loop tangent) x (axis), which is outward for a counter-clockwise loop.
MembraneMesh<3> closed_lateral_mesh(const std::vector<Eigen::Vector2d>& loop, double height, int along) {
  MembraneMesh<3> mesh;
  const int around = static_cast<int>(loop.size());
  mesh.rows = along + 1;
  mesh.reference.resize(3, around * mesh.rows);
  for (int k = 0; k < mesh.rows; ++k)
    for (int j = 0; j < around; ++j) {
      const int a = k * around + j;
      mesh.reference.col(a) << loop[j].x(), loop[j].y(), height * k / along;
      mesh.row.push_back(k);
      const int ring = k == 0 ? kBottomRing : (k == along ? kTopRing : kFreeNode);
      mesh.ring.push_back(ring);
      mesh.fixed.push_back(ring == kFreeNode ? 0 : 4);
    }
  for (int k = 0; k < along; ++k)
    for (int j = 0; j < around; ++j) {
      const int a = k * around + j, b = k * around + (j + 1) % around;
      const int c = b + around, d = a + around;
      mesh.elements.push_back({a, b, c});
      mesh.elements.push_back({a, c, d});
    }
  return mesh;
}

}  // namespace

template <>
MembraneMesh<3> lateral_membrane_mesh<3>(const std::string& shape, double width, double depth, double height,
                                         double edge_length) {
  if (!(edge_length > 0)) throw InputError("membrane.edge_length must be > 0 (m)");
  std::vector<Eigen::Vector2d> loop;
  if (shape == "cylinder") {
    const double radius = 0.5 * width;
    const int around = divisions(2 * kPi * radius, edge_length, 8);
    const double node_radius = radius / std::cos(kPi / around);
    for (int j = 0; j < around; ++j) {
      const double angle = 2 * kPi * j / around;
      loop.emplace_back(radius + node_radius * std::cos(angle), radius + node_radius * std::sin(angle));
    }
  } else if (shape == "prism") {
    const Eigen::Vector2d corners[5] = {{0, 0}, {width, 0}, {width, depth}, {0, depth}, {0, 0}};
    for (int side = 0; side < 4; ++side) {
      const Eigen::Vector2d from = corners[side], to = corners[side + 1];
      const int n = divisions((to - from).norm(), edge_length, 1);
      for (int s = 0; s < n; ++s) loop.push_back(from + (to - from) * (static_cast<double>(s) / n));
    }
  } else {
    throw InputError("specimen.shape = \"" + shape + "\": the membrane wraps a cylinder or a prism in 3D");
  }
  return closed_lateral_mesh(loop, height, divisions(height, edge_length, 2));
}

template <>
MembraneMesh<2> lateral_membrane_mesh<2>(const std::string& shape, double width, double, double height,
                                         double edge_length) {
  if (shape != "rectangle") throw InputError("specimen.shape = \"" + shape + "\": the 2D membrane wraps a rectangle");
  if (!(edge_length > 0)) throw InputError("membrane.edge_length must be > 0 (m)");
  const int along = divisions(height, edge_length, 2);
  MembraneMesh<2> mesh;
  mesh.rows = along + 1;
  mesh.reference.resize(2, 2 * mesh.rows);
  for (int side = 0; side < 2; ++side)
    for (int k = 0; k < mesh.rows; ++k) {
      const int a = side * mesh.rows + k;
      mesh.reference.col(a) << side * width, height * k / along;
      mesh.row.push_back(k);
      const int ring = k == 0 ? kBottomRing : (k == along ? kTopRing : kFreeNode);
      mesh.ring.push_back(ring);
      mesh.fixed.push_back(ring == kFreeNode ? 0 : 2);
    }
  // Left side bottom -> top, right side top -> bottom: both have their outward normal (-t_y, t_x).
  for (int k = 0; k < along; ++k) {
    mesh.elements.push_back({k, k + 1});
    mesh.elements.push_back({mesh.rows + k + 1, mesh.rows + k});
  }
  return mesh;
}

MembraneMesh<3> flat_membrane_patch(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                                    int n_u, int n_v) {
  MembraneMesh<3> mesh;
  mesh.rows = n_v + 1;
  mesh.reference.resize(3, (n_u + 1) * (n_v + 1));
  for (int j = 0; j <= n_v; ++j)
    for (int i = 0; i <= n_u; ++i) {
      const int a = j * (n_u + 1) + i;
      mesh.reference.col(a) = origin + u * (static_cast<double>(i) / n_u) + v * (static_cast<double>(j) / n_v);
      mesh.row.push_back(j);
      mesh.ring.push_back(kFreeNode);
      const bool boundary = i == 0 || j == 0 || i == n_u || j == n_v;
      mesh.fixed.push_back(boundary ? 7 : 0);
    }
  for (int j = 0; j < n_v; ++j)
    for (int i = 0; i < n_u; ++i) {
      const int a = j * (n_u + 1) + i, b = a + 1, c = b + n_u + 1, d = a + n_u + 1;
      mesh.elements.push_back({a, b, c});
      mesh.elements.push_back({a, c, d});
    }
  return mesh;
}

Eigen::Matrix3d membrane_element_frame(const Eigen::Vector3d& x0, const Eigen::Vector3d& x1, const Eigen::Vector3d& x2) {
  const Eigen::Vector3d n = (x1 - x0).cross(x2 - x0).normalized();
  const Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d e2 = axis - axis.dot(n) * n;
  Eigen::Vector3d e1;
  if (e2.norm() < 1e-6) {  // the triangle is across the axis: e1 along x (or y) projected
    e1 = Eigen::Vector3d::UnitX() - n.x() * n;
    if (e1.norm() < 1e-6) e1 = Eigen::Vector3d::UnitY() - n.y() * n;
    e1.normalize();
    e2 = n.cross(e1);
  } else {
    e2.normalize();
    e1 = e2.cross(n);
  }
  Eigen::Matrix3d frame;
  frame << e1, e2, n;
  return frame;
}

namespace {

// Corner coordinates in the frame (P0 = 0) and the inverse of J = [P1 P2].
Eigen::Matrix2d inverse_corner_matrix(const Eigen::Matrix3d& frame, const std::array<Eigen::Vector3d, 3>& X) {
  Eigen::Matrix2d J;
  for (int a = 1; a <= 2; ++a) {
    J(0, a - 1) = (X[a] - X[0]).dot(frame.col(0));
    J(1, a - 1) = (X[a] - X[0]).dot(frame.col(1));
  }
  return J.inverse();
}

}  // namespace

Eigen::Vector3d triangle_green_lagrange(const std::array<Eigen::Vector3d, 3>& X, const std::array<Eigen::Vector3d, 3>& x) {
  const Eigen::Matrix3d frame = membrane_element_frame(X[0], X[1], X[2]);
  Eigen::Matrix<double, 3, 2> edges;
  edges << x[1] - x[0], x[2] - x[0];
  const Eigen::Matrix<double, 3, 2> F = edges * inverse_corner_matrix(frame, X);
  const Eigen::Matrix2d E = 0.5 * (F.transpose() * F - Eigen::Matrix2d::Identity());
  return {E(0, 0), E(1, 1), E(0, 1)};
}

template <int Dim>
Membrane<Dim>::Membrane(const MembraneMesh<Dim>& mesh, const MembraneMaterial& material)
    : mesh_(mesh), material_(material), x_(mesh.reference), v_(Points::Zero(Dim, mesh.nodes())) {
  const double t = material.thickness, E = material.modulus, nu = material.poisson;
  if (!(t > 0) || !(E > 0) || !(material.density > 0) || !(nu > -1 && nu < 0.5))
    throw InputError("membrane: thickness, modulus and density must be > 0 and poisson in (-1, 0.5)");
  plane_stress_ << 1, nu, 0, nu, 1, 0, 0, 0, 0.5 * (1 - nu);
  plane_stress_ *= E / (1 - nu * nu);
  physical_mass_ = Eigen::VectorXd::Zero(mesh.nodes());
  for (const auto& nodes : mesh.elements) {
    Element el;
    if constexpr (Dim == 3) {
      const std::array<Eigen::Vector3d, 3> X = {mesh.reference.col(nodes[0]), mesh.reference.col(nodes[1]),
                                                mesh.reference.col(nodes[2])};
      const double area = 0.5 * (X[1] - X[0]).cross(X[2] - X[0]).norm();
      if (!(area > 0)) throw InputError("membrane: a degenerate triangle in the mesh");
      const Eigen::Matrix2d Jinv = inverse_corner_matrix(membrane_element_frame(X[0], X[1], X[2]), X);
      el.grad.col(1) = Jinv.row(0).transpose();
      el.grad.col(2) = Jinv.row(1).transpose();
      el.grad.col(0) = -el.grad.col(1) - el.grad.col(2);
      el.volume = area * t;
    } else {
      el.length = (mesh.reference.col(nodes[1]) - mesh.reference.col(nodes[0])).norm();
      if (!(el.length > 0)) throw InputError("membrane: a bar of zero length in the mesh");
      el.volume = el.length * t;  // unit thickness out of plane
    }
    for (int a = 0; a < Dim; ++a) physical_mass_(nodes[a]) += material.density * el.volume / Dim;
    elements_.push_back(el);
  }
  mass_ = physical_mass_;
}

template <int Dim>
void Membrane<Dim>::raise_masses(const Eigen::VectorXd& required) {
  mass_ = mass_.cwiseMax(required);
}

template <int Dim>
Eigen::Matrix<double, 3, 2> Membrane<Dim>::deformation_gradient(int e) const {
  Eigen::Matrix<double, 3, 2> F = Eigen::Matrix<double, 3, 2>::Zero();
  if constexpr (Dim == 3) {
    for (int a = 0; a < 3; ++a) F += x_.col(mesh_.elements[e][a]) * elements_[e].grad.col(a).transpose();
  }
  return F;
}

template <int Dim>
Eigen::Vector3d Membrane<Dim>::element_strain(int e) const {
  if constexpr (Dim == 3) {
    const auto F = deformation_gradient(e);
    const Eigen::Matrix2d E = 0.5 * (F.transpose() * F - Eigen::Matrix2d::Identity());
    return {E(0, 0), E(1, 1), E(0, 1)};
  } else {
    const double L0 = elements_[e].length;
    const double l = (x_.col(mesh_.elements[e][1]) - x_.col(mesh_.elements[e][0])).norm();
    return {0.5 * (l * l - L0 * L0) / (L0 * L0), 0.0, 0.0};
  }
}

template <int Dim>
Eigen::Vector3d Membrane<Dim>::element_stress(int e) const {
  const Eigen::Vector3d E = element_strain(e);
  if constexpr (Dim == 3) {
    const Eigen::Vector3d S = plane_stress_ * Eigen::Vector3d(E(0), E(1), 2 * E(2));
    return S;
  } else {
    return {material_.modulus * E(0), 0.0, 0.0};
  }
}

template <int Dim>
double Membrane<Dim>::forces(Points& f) const {
  f.setZero(Dim, node_count());
  double energy = 0.0;
  for (int e = 0; e < element_count(); ++e) {
    const auto& nodes = mesh_.elements[e];
    const Element& el = elements_[e];
    if constexpr (Dim == 3) {
      const auto F = deformation_gradient(e);
      const Eigen::Matrix2d E = 0.5 * (F.transpose() * F - Eigen::Matrix2d::Identity());
      const Eigen::Vector3d strain(E(0, 0), E(1, 1), 2 * E(0, 1));
      const Eigen::Vector3d s = plane_stress_ * strain;
      Eigen::Matrix2d S;
      S << s(0), s(2), s(2), s(1);
      const Eigen::Matrix<double, 3, 2> P = el.volume * F * S;  // V0 x first Piola-Kirchhoff
      for (int a = 0; a < 3; ++a) f.col(nodes[a]) -= P * el.grad.col(a);
      energy += 0.5 * el.volume * strain.dot(s);
    } else {
      const Point d = x_.col(nodes[1]) - x_.col(nodes[0]);
      const double L0 = el.length;
      const double strain = 0.5 * (d.squaredNorm() - L0 * L0) / (L0 * L0);
      const double S = material_.modulus * strain;
      const Point on_b = -(el.volume * S / (L0 * L0)) * d;
      f.col(nodes[1]) += on_b;
      f.col(nodes[0]) -= on_b;
      energy += 0.5 * el.volume * S * strain;
    }
  }
  add_pressure(f);
  return energy;
}

template <int Dim>
void Membrane<Dim>::add_pressure(Points& f) const {
  if (pressure_ == 0.0) return;
  for (const auto& nodes : mesh_.elements) {
    if constexpr (Dim == 3) {
      const Eigen::Vector3d x0 = x_.col(nodes[0]);
      const Eigen::Vector3d area = 0.5 * (x_.col(nodes[1]) - x0).cross(x_.col(nodes[2]) - x0);
      for (int a = 0; a < 3; ++a) f.col(nodes[a]) -= (pressure_ / 3.0) * area;
    } else {
      const Point t = x_.col(nodes[1]) - x_.col(nodes[0]);
      const Point outward(-t.y(), t.x());  // |outward| = length, unit thickness
      for (int a = 0; a < 2; ++a) f.col(nodes[a]) -= (pressure_ / 2.0) * outward;
    }
  }
}

template <int Dim>
double Membrane<Dim>::element_area(int e) const {
  const auto& nodes = mesh_.elements[e];
  if constexpr (Dim == 3) {
    const Eigen::Vector3d x0 = x_.col(nodes[0]);
    return 0.5 * (x_.col(nodes[1]) - x0).cross(x_.col(nodes[2]) - x0).norm();
  } else {
    return (x_.col(nodes[1]) - x_.col(nodes[0])).norm();
  }
}

template <int Dim>
Eigen::VectorXd Membrane<Dim>::nodal_area() const {
  Eigen::VectorXd area = Eigen::VectorXd::Zero(node_count());
  for (int e = 0; e < element_count(); ++e)
    for (int a = 0; a < Dim; ++a) area(mesh_.elements[e][a]) += element_area(e) / Dim;
  return area;
}

template <int Dim>
typename Membrane<Dim>::Points Membrane<Dim>::nodal_normal() const {
  Points n = Points::Zero(Dim, node_count());
  for (const auto& nodes : mesh_.elements) {
    Point area;
    if constexpr (Dim == 3) {
      const Eigen::Vector3d x0 = x_.col(nodes[0]);
      area = 0.5 * (x_.col(nodes[1]) - x0).cross(x_.col(nodes[2]) - x0);
    } else {
      const Point t = x_.col(nodes[1]) - x_.col(nodes[0]);
      area = Point(-t.y(), t.x());
    }
    for (int a = 0; a < Dim; ++a) n.col(nodes[a]) += area;
  }
  for (int a = 0; a < node_count(); ++a)
    if (n.col(a).norm() > 0) n.col(a).normalize();
  return n;
}

template <int Dim>
double Membrane<Dim>::stable_time_step() const {
  const double E = material_.modulus, nu = material_.poisson, rho = material_.density;
  const double speed = Dim == 3 ? std::sqrt(E / (rho * (1 - nu * nu))) : std::sqrt(E / rho);
  double smallest = 1e300;
  for (int e = 0; e < element_count(); ++e) {
    const auto& nodes = mesh_.elements[e];
    if constexpr (Dim == 3) {
      double longest = 0.0;
      for (int a = 0; a < 3; ++a)
        longest = std::max(longest, (x_.col(nodes[(a + 1) % 3]) - x_.col(nodes[a])).norm());
      smallest = std::min(smallest, 2.0 * element_area(e) / longest);  // smallest altitude
    } else {
      smallest = std::min(smallest, element_area(e));
    }
  }
  return smallest / speed;
}

template <int Dim>
int Membrane<Dim>::advance(double dt, const Points& external, const std::array<Point, 2>& platen_velocity) {
  if (dt <= 0.0) return 0;
  const int substeps = std::max(1, static_cast<int>(std::ceil(dt / (kSubstepSafety * stable_time_step()))));
  const double h = dt / substeps;
  const double lose = 1.0 - 0.5 * alpha_ * h, keep = 1.0 / (1.0 + 0.5 * alpha_ * h);
  Points f;
  for (int s = 0; s < substeps; ++s) {
    forces(f);
    f += external;
    for (int a = 0; a < node_count(); ++a) {
      const int ring = mesh_.ring[a];
      for (int k = 0; k < Dim; ++k) {
        if (mesh_.fixed[a] & (1 << k)) {
          v_(k, a) = ring == kFreeNode ? 0.0 : platen_velocity[ring](k);
        } else {
          v_(k, a) = (lose * v_(k, a) + h * f(k, a) / mass_(a)) * keep;
        }
        x_(k, a) += h * v_(k, a);
      }
    }
  }
  return substeps;
}

template <int Dim>
long Membrane<Dim>::relax(const Points& external, double tolerance, long max_steps) {
  Points f;
  // The force scale: the largest load on a node at the start.
  const double saved = pressure_;
  pressure_ = 0.0;
  forces(f);
  pressure_ = saved;
  Points load = -f;  // the pressure-free internal forces, removed below
  forces(f);
  load = f + load + external;
  double scale = 0.0;
  for (int a = 0; a < node_count(); ++a) scale = std::max(scale, load.col(a).norm());
  const std::array<Point, 2> still = {Point::Zero(), Point::Zero()};
  const double h = kSubstepSafety * stable_time_step();
  for (long step = 1; step <= max_steps; ++step) {
    advance(h, external, still);
    forces(f);
    f += external;
    double worst = 0.0;
    for (int a = 0; a < node_count(); ++a)
      for (int k = 0; k < Dim; ++k)
        if (!(mesh_.fixed[a] & (1 << k))) worst = std::max(worst, std::fabs(f(k, a)));
    if (worst <= tolerance * scale) return step;
  }
  return max_steps;
}

template <int Dim>
void Membrane<Dim>::save_checkpoint(StateWriter& w) const {
  w.values("x", x_.data(), x_.size());
  w.values("v", v_.data(), v_.size());
  w.values("mass", mass_.data(), mass_.size());
  w.value("pressure", pressure_);
  w.value("damping_coefficient", alpha_);
}

template <int Dim>
void Membrane<Dim>::load_checkpoint(StateReader& r) {
  r.values_into("x", x_.data(), x_.size());
  r.values_into("v", v_.data(), v_.size());
  r.values_into("mass", mass_.data(), mass_.size());
  pressure_ = r.real("pressure");
  alpha_ = r.real("damping_coefficient");
}

template class Membrane<2>;
template class Membrane<3>;

}  // namespace fjdem
