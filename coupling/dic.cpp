#include "coupling/dic.hpp"

#include <algorithm>
#include <cmath>

#include "core/state_archive.hpp"
#include "core/errors.hpp"
#include "coupling/membrane.hpp"
#include "coupling/membrane_coupling.hpp"
#include "core/transfer.hpp"

namespace fjdem {

DicScalar dic_scalar_named(const std::string& name) {
  if (name == "axial") return DicScalar::kAxial;
  if (name == "hoop" || name == "lateral") return DicScalar::kHoop;
  if (name == "max_shear") return DicScalar::kMaxShear;
  if (name == "equivalent") return DicScalar::kEquivalent;
  throw InputError("dic.scalar = \"" + name + "\": must be one of axial|hoop|lateral|max_shear|equivalent");
}

namespace {

// Horizontal part of the outward normal at each point (area-weighted over its triangles).
std::vector<Eigen::Vector3d> horizontal_normals(const DicSurface& s) {
  std::vector<Eigen::Vector3d> n(s.reference.size(), Eigen::Vector3d::Zero());
  for (const auto& t : s.triangles) {
    const Eigen::Vector3d area = (s.reference[t[1]] - s.reference[t[0]]).cross(s.reference[t[2]] - s.reference[t[0]]);
    for (int a : t) n[a] += area;
  }
  for (auto& v : n) {
    v.z() = 0.0;
    if (v.norm() > 0) v.normalize();
  }
  return n;
}

int intervals(double length, double spacing) {
  return std::max(1, static_cast<int>(std::lround(length / spacing)));
}

}  // namespace

DicSurface planar_dic_grid(double width, double height, double spacing) {
  if (!(spacing > 0) || spacing >= std::min(width, height))
    throw InputError("dic.spacing must be > 0 and below the specimen's width and height");
  const int nx = intervals(width - spacing, spacing), ny = intervals(height - spacing, spacing);
  DicSurface s;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) {
      s.reference.emplace_back(0.5 * spacing + (width - spacing) * i / nx, 0.0,
                               0.5 * spacing + (height - spacing) * j / ny);
      s.horizontal.push_back(Eigen::Vector3d::UnitX());
    }
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = b + nx + 1, d = a + nx + 1;
      s.triangles.push_back({a, b, c});
      s.triangles.push_back({a, c, d});
    }
  return s;
}

DicSurface lateral_dic_grid(const std::string& shape, double width, double depth, double height, double spacing) {
  const MembraneMesh<3> mesh = lateral_membrane_mesh<3>(shape, width, depth, height, spacing);
  DicSurface s;
  const Eigen::Vector3d axis(0.5 * width, 0.5 * width, 0.0);
  for (int a = 0; a < mesh.nodes(); ++a) {
    Eigen::Vector3d x = mesh.reference.col(a);
    if (shape == "cylinder") {  // on the surface itself, not at the facets' outer corners
      Eigen::Vector3d rho = x - axis;
      rho.z() = 0.0;
      x = axis + rho.normalized() * (0.5 * width) + Eigen::Vector3d(0, 0, x.z());
    }
    s.reference.push_back(x);
  }
  for (const auto& e : mesh.elements) s.triangles.push_back({e[0], e[1], e[2]});
  s.horizontal = horizontal_normals(s);
  return s;
}

Eigen::Vector3d dic_triangle_strain(const std::array<Eigen::Vector3d, 3>& reference,
                                    const std::array<Eigen::Vector3d, 3>& current) {
  return triangle_green_lagrange(reference, current);
}

double dic_strain_scalar(const Eigen::Vector3d& E, DicScalar scalar) {
  switch (scalar) {
    case DicScalar::kAxial: return E(1);
    case DicScalar::kHoop: return E(0);
    case DicScalar::kMaxShear: return std::sqrt(0.25 * (E(0) - E(1)) * (E(0) - E(1)) + E(2) * E(2));
    case DicScalar::kEquivalent: return std::sqrt(2.0 / 3.0 * (E(0) * E(0) + E(1) * E(1) + 2.0 * E(2) * E(2)));
  }
  return 0.0;
}

double sample_standard_deviation(const std::vector<double>& values) {
  const std::size_t n = values.size();
  if (n < 2) return 0.0;
  double mean = 0.0;
  for (double v : values) mean += v;
  mean /= n;
  double sum = 0.0;
  for (double v : values) sum += (v - mean) * (v - mean);
  return std::sqrt(sum / (n - 1));
}

DicField evaluate_dic(const DicSurface& s, const std::vector<Eigen::Vector3d>& current, DicScalar scalar) {
  const std::size_t n = s.reference.size();
  DicField f;
  f.displacement.resize(n);
  f.horizontal_displacement.resize(n);
  for (std::size_t a = 0; a < n; ++a) {
    f.displacement[a] = current[a] - s.reference[a];
    f.horizontal_displacement[a] = f.displacement[a].dot(s.horizontal[a]);
  }
  f.nodal_strain.assign(n, Eigen::Vector3d::Zero());
  std::vector<double> area(n, 0.0);
  for (const auto& t : s.triangles) {
    const std::array<Eigen::Vector3d, 3> X = {s.reference[t[0]], s.reference[t[1]], s.reference[t[2]]};
    const std::array<Eigen::Vector3d, 3> x = {current[t[0]], current[t[1]], current[t[2]]};
    const Eigen::Vector3d E = dic_triangle_strain(X, x);
    f.element_strain.push_back(E);
    const double A = 0.5 * (X[1] - X[0]).cross(X[2] - X[0]).norm();
    for (int a : t) {
      f.nodal_strain[a] += A * E;
      area[a] += A;
    }
  }
  f.scalar.resize(n);
  for (std::size_t a = 0; a < n; ++a) {
    if (area[a] > 0) f.nodal_strain[a] /= area[a];
    f.scalar[a] = dic_strain_scalar(f.nodal_strain[a], scalar);
    f.mean += f.scalar[a] / n;
  }
  f.deviation = sample_standard_deviation(f.scalar);
  return f;
}

DicWindow dic_window(const DicSurface& s, const std::vector<Eigen::Vector3d>& particles, double window) {
  DicWindow w;
  const double sigma = 0.5 * window;
  w.start.push_back(0);
  for (const auto& point : s.reference) {
    const std::size_t first = w.particle.size();
    double total = 0.0, nearest = 1e300;
    int nearest_particle = 0;
    for (std::size_t i = 0; i < particles.size(); ++i) {
      const double d2 = (particles[i] - point).squaredNorm();
      if (d2 < nearest) {
        nearest = d2;
        nearest_particle = static_cast<int>(i);
      }
      if (d2 > window * window) continue;
      const double weight = std::exp(-d2 / (2 * sigma * sigma));
      w.particle.push_back(static_cast<int>(i));
      w.weight.push_back(weight);
      total += weight;
    }
    if (w.particle.size() == first) {
      w.particle.push_back(nearest_particle);
      w.weight.push_back(1.0);
      total = 1.0;
    }
    for (std::size_t k = first; k < w.weight.size(); ++k) w.weight[k] /= total;
    w.start.push_back(static_cast<int>(w.particle.size()));
  }
  return w;
}

template <int Dim>
VirtualDic<Dim>::VirtualDic(const DicConfig& sp, const MembraneCoupling<Dim>* membrane)
    : scalar_(dic_scalar_named(sp.scalar)) {
  const double spacing = sp.spacing > 0 ? sp.spacing : 6.0 * sp.mean_radius;
  window_ = sp.window > 0 ? sp.window : spacing;
  if constexpr (Dim == 3) {
    if (membrane != nullptr) {
      membrane_ = membrane;
      for (const auto& e : membrane->membrane().mesh().elements) surface_.triangles.push_back({e[0], e[1], e[2]});
      surface_.reference = membrane_positions();
      surface_.horizontal = horizontal_normals(surface_);
      current_ = surface_.reference;
      return;
    }
  }
  if (Dim == 2) {
    surface_ = planar_dic_grid(sp.width, sp.height, spacing);
  } else {
    surface_ = lateral_dic_grid(sp.shape, sp.width, sp.depth, sp.height, spacing);
  }
  current_ = surface_.reference;
}

template <int Dim>
std::vector<Eigen::Vector3d> VirtualDic<Dim>::membrane_positions() const {
  std::vector<Eigen::Vector3d> out;
  const auto& x = membrane_->membrane().x();
  for (int a = 0; a < x.cols(); ++a) {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int k = 0; k < Dim; ++k) p(k) = x(k, a);
    out.push_back(p);
  }
  return out;
}

template <int Dim>
std::vector<Eigen::Vector3d> VirtualDic<Dim>::particle_positions(const Particles<Dim>& p) {
  auto x = Kokkos::create_mirror_view(p.x);
  copy_to_host(x, p.x);  // one device->host copy per DIC evaluation (grid DIC only)
  ++particle_copies_;
  std::vector<Eigen::Vector3d> out(p.count);
  for (int i = 0; i < p.count; ++i)
    out[i] = Dim == 3 ? Eigen::Vector3d(x(i, 0), x(i, 1), x(i, Dim - 1)) : Eigen::Vector3d(x(i, 0), 0.0, x(i, Dim - 1));
  return out;
}

template <int Dim>
void VirtualDic<Dim>::set_reference(const Particles<Dim>& p) {
  if (membrane_) {
    surface_.reference = membrane_positions();
    surface_.horizontal = horizontal_normals(surface_);
  } else {
    particles_reference_ = particle_positions(p);
    weights_ = dic_window(surface_, particles_reference_, window_);
    // Each point sits at its window's weighted centroid, so that a homogeneous deformation of the
    // particles moves the points homogeneously (the DIC's patch test).
    for (std::size_t a = 0; a < surface_.reference.size(); ++a) {
      Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
      for (int k = weights_.start[a]; k < weights_.start[a + 1]; ++k)
        centroid += weights_.weight[k] * particles_reference_[weights_.particle[k]];
      surface_.reference[a] = centroid;
    }
  }
  current_ = surface_.reference;
}

template <int Dim>
DicField VirtualDic<Dim>::evaluate(const Particles<Dim>& p) {
  if (membrane_) {
    current_ = membrane_positions();
  } else {
    const auto x = particle_positions(p);
    for (std::size_t a = 0; a < surface_.reference.size(); ++a) {
      Eigen::Vector3d u = Eigen::Vector3d::Zero();
      for (int k = weights_.start[a]; k < weights_.start[a + 1]; ++k) {
        const int i = weights_.particle[k];
        u += weights_.weight[k] * (x[i] - particles_reference_[i]);
      }
      current_[a] = surface_.reference[a] + u;
    }
  }
  return evaluate_dic(surface_, current_, scalar_);
}

namespace {

void save_points(StateWriter& w, const std::string& name, const std::vector<Eigen::Vector3d>& points) {
  std::vector<double> flat;
  for (const auto& p : points) flat.insert(flat.end(), p.data(), p.data() + 3);
  w.vector(name, flat);
}

std::vector<Eigen::Vector3d> load_points(const StateReader& r, const std::string& name) {
  const auto flat = r.vector<double>(name);
  if (flat.size() % 3 != 0) r.fail(name + " holds " + std::to_string(flat.size()) + " values, not triples");
  std::vector<Eigen::Vector3d> points(flat.size() / 3);
  for (std::size_t a = 0; a < points.size(); ++a) points[a] = Eigen::Vector3d(flat[3 * a], flat[3 * a + 1], flat[3 * a + 2]);
  return points;
}

}  // namespace

template <int Dim>
void VirtualDic<Dim>::save_checkpoint(StateWriter& w) const {
  save_points(w, "reference", surface_.reference);
  save_points(w, "horizontal", surface_.horizontal);
  save_points(w, "current", current_);
  save_points(w, "particles_reference", particles_reference_);
  w.vector("window_start", weights_.start);
  w.vector("window_particle", weights_.particle);
  w.vector("window_weight", weights_.weight);
  w.value("particle_copies", particle_copies_);
}

template <int Dim>
void VirtualDic<Dim>::load_checkpoint(StateReader& r) {
  const std::size_t points = surface_.reference.size();
  surface_.reference = load_points(r, "reference");
  surface_.horizontal = load_points(r, "horizontal");
  current_ = load_points(r, "current");
  if (surface_.reference.size() != points || current_.size() != points)
    r.fail("the DIC points are not the " + std::to_string(points) + " of this scene");
  particles_reference_ = load_points(r, "particles_reference");
  weights_.start = r.vector<int>("window_start");
  weights_.particle = r.vector<int>("window_particle");
  weights_.weight = r.vector<double>("window_weight");
  particle_copies_ = r.integer("particle_copies");
}

template class VirtualDic<2>;
template class VirtualDic<3>;

}  // namespace fjdem
