// Wall kernels (kernels/walls.hpp), compiled once for Dim = 2 and 3.
#include "kernels/walls.hpp"

namespace fjdem {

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

void sum_wall_partials(const WallPartials& partials, const Kokkos::View<double***>& block_sums, int particles,
                       int walls, const Kokkos::View<double*>& sums) {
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
  // The blocks in block order, in one thread: the same sums as adding them on the host.
  Kokkos::parallel_for("wall_block_total", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    for (int k = 0; k < walls * columns; ++k) sums(k) = 0.0;
    for (int b = 0; b < blocks; ++b)
      for (int w = 0; w < walls; ++w)
        for (int k = 0; k < columns; ++k) sums(w * columns + k) += block_sums(b, w, k);
  });
}

template void add_wall_forces<2>(const Particles<2>&, const WallSet<2>&, const ContactLaw&, double,
                                 const Kokkos::View<double***>&, const WallPartials&);
template void add_wall_forces<3>(const Particles<3>&, const WallSet<3>&, const ContactLaw&, double,
                                 const Kokkos::View<double***>&, const WallPartials&);

}  // namespace fjdem
