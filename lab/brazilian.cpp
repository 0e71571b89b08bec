#include "lab/brazilian.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/errors.hpp"

namespace fjdem {

SpecimenData brazilian_disc(const SpecimenData& packed) {
  const int dim = packed.dimension;
  if (dim == 3 && packed.shape != "cylinder")
    throw InputError("loading.mode = \"brazilian\": a 3D disc is cut from a cylinder, not a " + packed.shape +
                     " (specimen.shape)");
  SpecimenData disc = packed;
  disc.shape = "disc";
  disc.x.clear();
  disc.radius.clear();
  const double diameter = dim == 2 ? std::min(packed.width, packed.height) : packed.width;
  const double thickness = dim == 2 ? 1.0 : std::min(packed.height, 0.5 * diameter);
  const double cx = 0.5 * packed.width, cy = 0.5 * (dim == 2 ? packed.height : packed.width), mid = 0.5 * packed.height;
  double lowest = std::numeric_limits<double>::infinity(), highest = -lowest;
  for (std::size_t i = 0; i < packed.count(); ++i) {
    const double* x = &packed.x[i * dim];
    const double r = packed.radius[i];
    // In-plane coordinates of the disc (a, b: b along the loading axis) and, in 3D, the axis c.
    const double a = x[0] - cx, b = x[1] - cy;
    if (std::hypot(a, b) + r > 0.5 * diameter) continue;
    if (dim == 3 && std::fabs(x[2] - mid) + r > 0.5 * thickness) continue;
    disc.radius.push_back(r);
    disc.x.push_back(a + 0.5 * diameter);
    if (dim == 3) disc.x.push_back(x[2] - mid + 0.5 * thickness);  // the disc axis along y
    disc.x.push_back(b);                                            // loading axis: y in 2D, z in 3D
    lowest = std::min(lowest, b - r);
    highest = std::max(highest, b + r);
  }
  if (disc.radius.size() < 10)
    throw InputError("loading.mode = \"brazilian\": the disc cut from the specimen holds " +
                     std::to_string(disc.radius.size()) + " particles; it needs a larger specimen or smaller particles");
  for (std::size_t i = 0; i < disc.count(); ++i) disc.x[i * dim + dim - 1] -= lowest;  // platens touch it
  disc.width = diameter;
  disc.depth = thickness;
  disc.height = highest - lowest;
  return disc;
}

double brazilian_thickness(const SpecimenData& disc) { return disc.dimension == 2 ? 1.0 : disc.depth; }

template <int Dim>
WallSet<Dim> brazilian_platens(double height, double platen_friction) {
  WallSet<Dim> set;
  for (int k = 0; k < 2; ++k) {
    Wall<Dim> w;
    w.kind = kPlaneWall;
    w.point[Dim - 1] = k == 0 ? 0.0 : height;
    w.normal[Dim - 1] = k == 0 ? 1.0 : -1.0;
    w.friction = platen_friction;
    set.wall[set.count++] = w;
  }
  return set;
}

template WallSet<2> brazilian_platens<2>(double, double);
template WallSet<3> brazilian_platens<3>(double, double);

}  // namespace fjdem
