// Virtual digital image correlation (spec: membrane-and-dic.md, Virtual DIC). DIC points are the
// membrane nodes (3D with membrane) or a regular grid over the specimen's face (2D) or lateral
// surface (3D without membrane), whose displacement is a Gaussian-weighted mean of the
// displacements of the particles within a window around each point at the reference, as a DIC
// subset follows the material. Per evaluation: Green-Lagrange strain per triangle of points (in
// the local surface frame: e1 hoop / lateral, e2 axial), nodal values by area-weighted
// averaging, one scalar per node, and S, the sample standard deviation of that scalar over the
// nodes. docs/membrane.md has the formulas and choices.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

#include "core/particles.hpp"

namespace fjdem {

template <int Dim>
class MembraneCoupling;
class StateWriter;  // core/state_archive.hpp
class StateReader;

enum class DicScalar { kAxial, kHoop, kMaxShear, kEquivalent };
// "axial" | "hoop" | "lateral" (the same component as hoop) | "max_shear" | "equivalent".
DicScalar dic_scalar_named(const std::string& name);

// Points and triangles in 3D coordinates; a 2D specimen's face is embedded as (x, 0, y), so the
// loading axis is always z and the triangles' normal is -y (towards a viewer of the face).
struct DicSurface {
  std::vector<Eigen::Vector3d> reference;     // positions at the reference, m
  std::vector<std::array<int, 3>> triangles;  // counter-clockwise seen from outside
  std::vector<Eigen::Vector3d> horizontal;    // unit horizontal direction of each point's u_horizontal
};

// A regular grid over the 2D face [0, width] x [0, height], spacing about `spacing`, inset by
// half a spacing from the edges.
DicSurface planar_dic_grid(double width, double height, double spacing);
// A grid on the lateral surface of a 3D cylinder or prism (the membrane's mesh at the surface).
DicSurface lateral_dic_grid(const std::string& shape, double width, double depth, double height, double spacing);

// Green-Lagrange strain (E11, E22, E12) of one triangle of points, reference to current.
Eigen::Vector3d dic_triangle_strain(const std::array<Eigen::Vector3d, 3>& reference,
                                    const std::array<Eigen::Vector3d, 3>& current);
// The scalar of a strain (E11 hoop/lateral, E22 axial, E12): axial E22; hoop E11; max_shear
// sqrt(((E11 - E22) / 2)^2 + E12^2); equivalent sqrt(2/3 (E11^2 + E22^2 + 2 E12^2)).
double dic_strain_scalar(const Eigen::Vector3d& strain, DicScalar scalar);
// sqrt(sum (x - mean)^2 / (n - 1)); 0 for fewer than two values.
double sample_standard_deviation(const std::vector<double>& values);

struct DicField {
  std::vector<Eigen::Vector3d> displacement;    // per point, m
  std::vector<double> horizontal_displacement;  // per point, along DicSurface::horizontal, m
  std::vector<Eigen::Vector3d> element_strain;  // per triangle
  std::vector<Eigen::Vector3d> nodal_strain;    // per point, area-weighted over its triangles
  std::vector<double> scalar;                   // per point
  double mean = 0, deviation = 0;               // of the scalar: mean and S
};

// Strains, scalars and S from the points' current positions.
DicField evaluate_dic(const DicSurface& surface, const std::vector<Eigen::Vector3d>& current, DicScalar scalar);

// Fixed particle weights of each point's window (chosen at the reference): w = exp(-d^2 /
// (2 sigma^2)), sigma = window / 2, over particles whose centre is within `window` of the point;
// a point with none takes its nearest particle. VirtualDic then moves each grid point to its
// window's weighted centroid.
struct DicWindow {
  std::vector<int> start;  // points + 1
  std::vector<int> particle;
  std::vector<double> weight;  // normalised per point
};
DicWindow dic_window(const DicSurface& surface, const std::vector<Eigen::Vector3d>& particles, double window);

// What a virtual DIC measures and where: the scalar, the grid and the windows, and the specimen's
// container that a grid covers when there is no membrane.
struct DicConfig {
  std::string scalar = "max_shear";  // see dic_scalar_named
  double spacing = 0.0;              // m, grid spacing; 0 = 6 mean radii
  double window = 0.0;               // m, window radius around a point; 0 = the spacing
  std::string shape;                 // the container: "box" (2D), "cylinder" or "prism" (3D)
  double width = 0, depth = 0, height = 0;  // m
  double mean_radius = 0;            // m, of the particles
};

// The virtual DIC of a laboratory test: its points, the reference, evaluations.
template <int Dim>
class VirtualDic {
 public:
  // On the membrane's nodes when `membrane` is given in 3D, else on a grid over the specimen
  // (its container's size; spacing 0 = 6 mean radii, window 0 = the spacing).
  VirtualDic(const DicConfig& config, const MembraneCoupling<Dim>* membrane);
  // The reference: the start of axial loading.
  void set_reference(const Particles<Dim>& p);
  DicField evaluate(const Particles<Dim>& p);
  const DicSurface& surface() const { return surface_; }
  DicScalar scalar() const { return scalar_; }
  bool on_membrane() const { return membrane_ != nullptr; }
  // Current positions of the points in the last evaluation (3D coordinates as in DicSurface).
  const std::vector<Eigen::Vector3d>& current() const { return current_; }
  long particle_copies() const { return particle_copies_; }  // device->host copies of x
  // The reference, the windows and the last evaluation (io/checkpoint.hpp).
  void save_checkpoint(StateWriter& w) const;
  void load_checkpoint(StateReader& r);

 private:
  std::vector<Eigen::Vector3d> particle_positions(const Particles<Dim>& p);
  std::vector<Eigen::Vector3d> membrane_positions() const;

  const MembraneCoupling<Dim>* membrane_ = nullptr;
  DicSurface surface_;
  DicScalar scalar_;
  double window_ = 0;
  DicWindow weights_;
  std::vector<Eigen::Vector3d> particles_reference_, current_;
  long particle_copies_ = 0;
};

extern template class VirtualDic<2>;
extern template class VirtualDic<3>;

}  // namespace fjdem
