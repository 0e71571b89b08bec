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
                     const Kokkos::View<double***>& shear, const WallPartials& partials) {
  auto x = p.x; auto v = p.v; auto omega = p.omega; auto radius = p.radius; auto mass = p.mass;
  auto force = p.force; auto moment = p.moment;
  auto partial = partials.value; auto active = partials.active;
  Kokkos::parallel_for("wall_forces", p.count, KOKKOS_LAMBDA(int i) {
    const Vec<Dim> xi = load<Dim>(x, i);
    const Vec<Dim> vi = load<Dim>(v, i);
    const Spin<Dim> wi = load<kSpinDim<Dim>>(omega, i);
    Vec<Dim> f_total = load<Dim>(force, i);
    Spin<Dim> m_total = load<kSpinDim<Dim>>(moment, i);
    for (int w = 0; w < walls.count; ++w) {
      const auto g = wall_geometry<Dim>(walls.wall[w], xi, radius(i));
      // Apart, with no history (an inactive row holds none): the law would return zeros.
      if (g.gap >= 0.0 && !active(i, w)) continue;
      ContactLaw wall_law = law;
      wall_law.friction = walls.wall[w].friction;
      // A row left inactive by the step before holds no shear (apart, the spring let go), so its
      // history is not read.
      Vec<Dim> fs = Vec<Dim>::zero();
      if (active(i, w))
        for (int k = 0; k < Dim; ++k) fs[k] = shear(i, w, k);
      const Vec<Dim> fs_before = fs;
      const Vec<Dim> du = (vi + cross(wi, g.point - xi)) - g.wall_velocity;
      const double kn = wall_normal_stiffness<Dim>(radius(i), law);
      const auto f = linear_contact_law<Dim>(g.normal, g.gap, du, kn, mass(i), wall_law, dt, fs);
      for (int k = 0; k < Dim; ++k)
        if (fs[k] != fs_before[k]) shear(i, w, k) = fs[k];
      // Apart and without a spring to let go, every column is zero: skip the row.
      const bool acts = f.touching || f.dissipated != 0.0;
      active(i, w) = acts ? 1 : 0;
      if (!acts) continue;
      using Col = WallColumn<Dim>;
      for (int k = 0; k < Dim; ++k) partial(i, w, Col::kForce + k) = f.on_b[k];
      partial(i, w, Col::kNormalForce) = dot(f.on_b, g.normal);
      partial(i, w, Col::kStiffness) = f.normal_stiffness;
      partial(i, w, Col::kElastic) = f.elastic_energy;
      partial(i, w, Col::kDissipated) = f.dissipated;
      partial(i, w, Col::kPower) = dot(f.on_b, g.wall_velocity);
      if (f.touching) {
        f_total += f.on_b;
        m_total += cross(g.point - xi, f.on_b);
      }
    }
    store<Dim>(force, i, f_total);
    store<kSpinDim<Dim>>(moment, i, m_total);
  });
}

// Sums the active rows of the partials over particles in fixed blocks, in particle order
// (deterministic on every backend). Returns sums[w * columns + k] on the host.
// block_sums must have (particles + kWallBlock - 1) / kWallBlock rows.
constexpr int kWallBlock = 256;
constexpr int kMaxWallColumns = 8;
static_assert(WallColumn<3>::kCount <= kMaxWallColumns, "a block sum holds every column");
inline std::vector<double> sum_wall_partials(const WallPartials& partials, const Kokkos::View<double***>& block_sums,
                                             int particles, int walls) {
  constexpr int kBlock = kWallBlock;
  auto partial = partials.value; auto active = partials.active;
  const int columns = static_cast<int>(partial.extent(2));
  const int blocks = (particles + kBlock - 1) / kBlock;
  Kokkos::parallel_for("wall_block_sums", blocks, KOKKOS_LAMBDA(int b) {
    const int end = compat::min(particles, (b + 1) * kBlock);
    for (int w = 0; w < walls; ++w) {
      double s[kMaxWallColumns];
      for (int k = 0; k < columns; ++k) s[k] = 0.0;
      for (int i = b * kBlock; i < end; ++i)
        if (active(i, w))
          for (int k = 0; k < columns; ++k) s[k] += partial(i, w, k);
      for (int k = 0; k < columns; ++k) block_sums(b, w, k) = s[k];
    }
  });
  auto host = Kokkos::create_mirror_view(block_sums);
  Kokkos::deep_copy(host, block_sums);  // the one device->host copy of wall forces per step
  std::vector<double> sums(static_cast<size_t>(walls) * columns, 0.0);
  for (int b = 0; b < blocks; ++b)
    for (int w = 0; w < walls; ++w)
      for (int k = 0; k < columns; ++k) sums[w * columns + k] += host(b, w, k);
  return sums;
}

}  // namespace fjdem
