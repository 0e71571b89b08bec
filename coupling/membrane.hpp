// The FEM membrane around the specimen (host, Eigen; spec: membrane-and-dic.md, Membrane).
// 3D: constant-strain membrane triangles, large displacement, St. Venant-Kirchhoff, plane stress
// (Green-Lagrange E, second Piola-Kirchhoff S = D E, internal forces V0 F S grad N). 2D: two-node
// bars of axial stiffness Em tm per unit thickness (same rules, one strain component). Lumped
// masses, a follower pressure on the current element normals, explicit central differences with
// mass-proportional damping, sub-cycled inside one coupling step. docs/membrane.md has the formulas.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

namespace fjdem {

class StateWriter;  // core/state_archive.hpp
class StateReader;

struct MembraneMaterial {
  double thickness = 0.5e-3;  // tm, m
  double modulus = 1.5e6;     // Em, Pa (latex / neoprene sleeve)
  double poisson = 0.45;      // nu_m
  double density = 1100.0;    // rho_m, kg/m^3
  // Mass-proportional damping c = 2 zeta omega_c m, zeta this fraction, omega_c the frequency of
  // a node on its particle contacts (docs/membrane.md).
  double damping = 0.2;
};

// Which platen a node follows: none, or one of the two (row 0 at the bottom, the last at the top).
enum MembraneRing : int { kFreeNode = -1, kBottomRing = 0, kTopRing = 1 };

// A structured mesh: rows of nodes along the loading axis (the last coordinate), elements with
// Dim nodes ordered so that their normal points out of the specimen (3D: (x1-x0) x (x2-x0);
// 2D: the segment a->b has its outward normal (-t_y, t_x), t = b - a).
template <int Dim>
struct MembraneMesh {
  using Points = Eigen::Matrix<double, Dim, Eigen::Dynamic>;
  Points reference;                            // node positions, stress free, m
  std::vector<std::array<int, Dim>> elements;  // triangles (3D) or bars (2D)
  std::vector<int> row;                        // along-axis index of each node
  std::vector<int> ring;                       // MembraneRing of each node
  std::vector<int> fixed;                      // bit k: component k prescribed (rings: the axial one)
  int rows = 0;
  int nodes() const { return static_cast<int>(reference.cols()); }
};

// The lateral surface of the specimen: 3D "cylinder" (about the axis x = y = width/2) or
// "prism" ([0, width] x [0, depth]), circumference x height, edges close to edge_length; 2D
// "rectangle": a chain of bars on each side x = 0 and x = width. The cylinder's nodes sit at
// R / cos(pi / n) so that the flat facets touch the circle of radius R, not cut it. The rings
// (first and last row) follow their platen along the axis and are free across it.
template <int Dim>
MembraneMesh<Dim> lateral_membrane_mesh(const std::string& shape, double width, double depth, double height,
                                        double edge_length);
template <>
MembraneMesh<2> lateral_membrane_mesh<2>(const std::string&, double, double, double, double);
template <>
MembraneMesh<3> lateral_membrane_mesh<3>(const std::string&, double, double, double, double);

// A flat rectangular patch origin + s u + t v (s, t in [0, 1]), n_u x n_v quads split in two
// triangles, normal (outward) along u x v; its boundary nodes are fixed (tests).
MembraneMesh<3> flat_membrane_patch(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                                    int n_u, int n_v);

template <int Dim>
class Membrane {
 public:
  using Points = Eigen::Matrix<double, Dim, Eigen::Dynamic>;
  using Point = Eigen::Matrix<double, Dim, 1>;

  Membrane(const MembraneMesh<Dim>& mesh, const MembraneMaterial& material);

  const MembraneMesh<Dim>& mesh() const { return mesh_; }
  const MembraneMaterial& material() const { return material_; }
  int node_count() const { return mesh_.nodes(); }
  int element_count() const { return static_cast<int>(mesh_.elements.size()); }

  // Nodal state. Velocities are those of the last half step (central differences).
  Points& x() { return x_; }
  const Points& x() const { return x_; }
  Points& v() { return v_; }
  const Points& v() const { return v_; }
  const Eigen::VectorXd& mass() const { return mass_; }
  const Eigen::VectorXd& physical_mass() const { return physical_mass_; }

  // Confining pressure (Pa) on the current normals, > 0 pushing the membrane into the specimen.
  void set_pressure(double p) { pressure_ = p; }
  double pressure() const { return pressure_; }
  // Mass-proportional damping coefficient alpha (1/s): the damping force is -alpha m v.
  void set_damping_coefficient(double alpha) { alpha_ = alpha; }
  double damping_coefficient() const { return alpha_; }
  // Raises node masses to at least `required` (mass scaling for the coupled step; never lowers).
  void raise_masses(const Eigen::VectorXd& required);

  // Element strain in its reference frame (e1 hoop/lateral, e2 axial; see element_frame):
  // 3D (E11, E22, E12); 2D (E along the bar, 0, 0). And the matching 2nd Piola-Kirchhoff stress.
  Eigen::Vector3d element_strain(int e) const;
  Eigen::Vector3d element_stress(int e) const;
  // Restoring internal forces plus the pressure load at the current positions; returns the
  // strain energy (J).
  double forces(Points& f) const;
  // Current area of each element (3D) or length x unit thickness (2D), m^2.
  double element_area(int e) const;
  // Current tributary area of each node (a third of its triangles, half of its bars), m^2.
  Eigen::VectorXd nodal_area() const;
  // Current outward unit normal at each node (area-weighted).
  Points nodal_normal() const;

  // The explicit step of the membrane alone: min over elements of the smallest altitude (or bar
  // length) over the dilatational wave speed with the physical density.
  double stable_time_step() const;
  // Advances by dt with external forces held constant, in as many equal substeps as the stable
  // step asks for; prescribed components move with platen_velocity[ring] (0 for other fixed
  // nodes). Returns the number of substeps.
  int advance(double dt, const Points& external, const std::array<Point, 2>& platen_velocity);
  // Dynamic relaxation to rest under the pressure and `external` (tests): advances until the
  // largest unbalanced nodal force is below tolerance x the largest pressure load; returns the
  // steps taken.
  long relax(const Points& external, double tolerance, long max_steps);

  // The nodal state, the masses as raised, the pressure and the damping (io/checkpoint.hpp);
  // loading needs a membrane built from the same mesh.
  void save_checkpoint(StateWriter& w) const;
  void load_checkpoint(StateReader& r);

 private:
  // Reference data of one element: volume (A0 tm, or L0 tm), shape-function gradients in the
  // element frame (3D), reference length (2D).
  struct Element {
    double volume = 0;
    Eigen::Matrix<double, 2, 3> grad = Eigen::Matrix<double, 2, 3>::Zero();  // dN_a/dP, a = 0..2
    double length = 0;
  };
  Eigen::Matrix<double, 3, 2> deformation_gradient(int e) const;  // 3D: dx/dP
  void add_pressure(Points& f) const;

  MembraneMesh<Dim> mesh_;
  MembraneMaterial material_;
  std::vector<Element> elements_;
  Points x_, v_;
  Eigen::VectorXd mass_, physical_mass_;
  double pressure_ = 0.0, alpha_ = 0.0;
  Eigen::Matrix3d plane_stress_;  // D on (E11, E22, 2 E12)
};

// The element frame of a reference triangle: e1 = e2 x n (hoop / lateral), e2 = the loading
// axis projected on the triangle (axial), n its outward normal; for a triangle normal to the
// axis (a flat patch across it), e1 along x projected on it (y if x is normal to it), e2 = n x e1.
// Columns e1, e2, n.
Eigen::Matrix3d membrane_element_frame(const Eigen::Vector3d& x0, const Eigen::Vector3d& x1, const Eigen::Vector3d& x2);

// Green-Lagrange strain (E11, E22, E12) of a triangle from its reference (X) to its current
// (x) corners, in the frame of the reference triangle (membrane_element_frame).
Eigen::Vector3d triangle_green_lagrange(const std::array<Eigen::Vector3d, 3>& X, const std::array<Eigen::Vector3d, 3>& x);

extern template class Membrane<2>;
extern template class Membrane<3>;

}  // namespace fjdem
