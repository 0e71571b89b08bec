// Rigid walls: planes (platens, lateral walls) and, in 3D, a cylinder about the z axis. Walls
// move with a prescribed velocity that the host sets each step (servo control lives in
// core/walls). The kernel adds wall forces to the particles and leaves per-particle partial sums
// that are reduced in fixed blocks, so that wall forces are the same on every backend.
#pragma once
#include <Kokkos_Core.hpp>
#include <vector>

#include "core/compat.hpp"
#include "core/particles.hpp"
#include "kernels/linear_contact.hpp"

namespace fjdem {

constexpr int kMaxWalls = 8;
enum WallKind : int { kPlaneWall = 0, kCylinderWall = 1 };

template <int Dim>
struct Wall {
  int kind = kPlaneWall;
  Vec<Dim> point = Vec<Dim>::zero();     // plane: a point on it; cylinder: a point on the axis
  Vec<Dim> normal = Vec<Dim>::zero();    // plane: unit normal pointing to the particles
  Vec<Dim> velocity = Vec<Dim>::zero();  // m/s, rigid translation
  double radius = 0.0;                   // cylinder radius, m
  double radial_velocity = 0.0;          // cylinder, m/s, > 0 expanding
  double friction = 0.0;
};

template <int Dim>
struct WallSet {
  int count = 0;
  Wall<Dim> wall[kMaxWalls];
};

// Columns of the per-particle partial sums (one row per particle and wall). Enumerators, not
// static constexpr members: View indices bind by reference, and nvcc has no device definition of
// a static member.
template <int Dim>
struct WallColumn {
  enum : int {
    kForce = 0,             // force on the particle, Dim components, N
    kNormalForce = Dim,     // its component along the wall normal, N
    kStiffness = Dim + 1,   // kn of the contact, N/m
    kElastic = Dim + 2,     // J stored
    kDissipated = Dim + 3,  // J lost this step
    kPower = Dim + 4,       // force . wall surface velocity, W
    kCount = Dim + 5
  };
};

// Per-particle wall sums of one step: value(i, slot, WallColumn), valid only where active(i, slot)
// is 1. Most particles touch no wall, so their rows are neither written nor read again. An inactive
// wall row also says that particle i holds no shear history against wall `slot`: whoever sets
// the history (a checkpoint) sets the flags to 1.
struct WallPartials {
  Kokkos::View<double***> value;
  Kokkos::View<unsigned char**> active;
};

// Geometry of a particle against a wall: n from the wall to the particle, gap, contact point,
// and the velocity of the wall surface there.
template <int Dim>
struct WallGeometry {
  Vec<Dim> normal;
  double gap;
  Vec<Dim> point;
  Vec<Dim> wall_velocity;
};

template <int Dim>
KOKKOS_INLINE_FUNCTION WallGeometry<Dim> wall_geometry(const Wall<Dim>& w, const Vec<Dim>& x, double r) {
  WallGeometry<Dim> g;
  g.wall_velocity = w.velocity;
  if (w.kind == kCylinderWall) {
    Vec<Dim> rho = x - w.point;
    rho[Dim - 1] = 0.0;  // axis along the last coordinate
    const double dist = norm(rho);
    const Vec<Dim> outward = dist > 0.0 ? (1.0 / dist) * rho : Vec<Dim>::zero();
    g.normal = -outward;
    g.gap = w.radius - dist - r;
    g.wall_velocity += w.radial_velocity * outward;
  } else {
    g.normal = w.normal;
    g.gap = dot(x - w.point, w.normal) - r;
  }
  g.point = x - (r + 0.5 * g.gap) * g.normal;
  return g;
}

// Adds wall forces to p.force / p.moment and leaves their sums in partials (slots 0 .. walls - 1).
template <int Dim>
void add_wall_forces(const Particles<Dim>& p, const WallSet<Dim>& walls, const ContactLaw& law, double dt,
                     const Kokkos::View<double***>& shear, const WallPartials& partials);
extern template void add_wall_forces<2>(const Particles<2>&, const WallSet<2>&, const ContactLaw&, double,
                                        const Kokkos::View<double***>&, const WallPartials&);
extern template void add_wall_forces<3>(const Particles<3>&, const WallSet<3>&, const ContactLaw&, double,
                                        const Kokkos::View<double***>&, const WallPartials&);

// Sums the active rows of the partials over particles in fixed blocks, in particle order
// (deterministic on every backend), into sums(w * columns + k) on the device: no read-back.
// block_sums must have (particles + kWallBlock - 1) / kWallBlock rows.
constexpr int kWallBlock = 256;
constexpr int kMaxWallColumns = 8;
static_assert(WallColumn<3>::kCount <= kMaxWallColumns, "a block sum holds every column");
void sum_wall_partials(const WallPartials& partials, const Kokkos::View<double***>& block_sums, int particles,
                       int walls, const Kokkos::View<double*>& sums);

}  // namespace fjdem
