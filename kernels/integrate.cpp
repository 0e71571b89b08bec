// Integration and gather kernels (kernels/integrate.hpp), compiled once for Dim = 2 and 3.
#include "kernels/integrate.hpp"
#include "core/transfer.hpp"

namespace fjdem {

template <int Dim>
void gather_contact_forces(const Particles<Dim>& p, const ContactStore<Dim>& s, const Vec<Dim>& gravity) {
  auto force = p.force; auto moment = p.moment; auto mass = p.mass;
  auto start = s.particle_start; auto entries = s.particle_entries;
  auto on_second = s.force_on_second; auto m_first = s.moment_on_first; auto m_second = s.moment_on_second;
  Kokkos::parallel_for("gather_contact_forces", p.count, KOKKOS_LAMBDA(int i) {
    Vec<Dim> f = mass(i) * gravity;
    Spin<Dim> m = Spin<Dim>::zero();
    for (int e = start(i); e < start(i + 1); ++e) {
      const int c = entries(e) >> 1;
      if (entries(e) & 1) {
        f += load<Dim>(on_second, c);
        m += load<kSpinDim<Dim>>(m_second, c);
      } else {
        f -= load<Dim>(on_second, c);
        m += load<kSpinDim<Dim>>(m_first, c);
      }
    }
    store<Dim>(force, i, f);
    store<kSpinDim<Dim>>(moment, i, m);
  });
}

template <int Dim>
void half_kick(const Particles<Dim>& p, double dt, double alpha, bool drift, const Kokkos::View<double>& damping_work,
               const Kokkos::View<unsigned char*>& skip) {
  const bool skipping = skip.extent(0) > 0;
  auto x = p.x; auto v = p.v; auto omega = p.omega;
  auto force = p.force; auto moment = p.moment; auto mass = p.mass; auto inertia = p.inertia;
  auto fixed = p.fixed;
  const double h = 0.5 * dt;
  Kokkos::parallel_reduce("half_kick", p.count, KOKKOS_LAMBDA(int i, double& total) {
    // Summed here and added once: the reduction's slot is in memory, so each addition to it waits
    // for the one before.
    double work = 0.0;
    for (int k = 0; k < Dim; ++k) {
      if (!(fixed(i) & kFixVelocity)) {
        const double fd = alpha > 0.0 ? local_damping(force(i, k), v(i, k), alpha) : 0.0;
        const double v_old = v(i, k);
        v(i, k) += h * (force(i, k) + fd) / mass(i);
        work += fd * 0.5 * (v_old + v(i, k)) * h;
      }
      if (drift) x(i, k) += dt * v(i, k);
    }
    if (fixed(i) & kFixSpin) {
      if (!(skipping && skip(i))) total += work;
      return;
    }
    for (int k = 0; k < kSpinDim<Dim>; ++k) {
      const double md = alpha > 0.0 ? local_damping(moment(i, k), omega(i, k), alpha) : 0.0;
      const double w_old = omega(i, k);
      omega(i, k) += h * (moment(i, k) + md) / inertia(i);
      work += md * 0.5 * (w_old + omega(i, k)) * h;
    }
    if (!(skipping && skip(i))) total += work;
  }, damping_work);
}

namespace {

template <int Dim>
struct KineticEnergy {
  typename Particles<Dim>::Vectors v;
  typename Particles<Dim>::Spins omega;
  Kokkos::View<double*> mass, inertia;
  Kokkos::View<unsigned char*> skip;
  bool skipping;
  KineticEnergy(const Particles<Dim>& p, const Kokkos::View<unsigned char*>& s)
      : v(p.v), omega(p.omega), mass(p.mass), inertia(p.inertia), skip(s), skipping(s.extent(0) > 0) {}
  KOKKOS_INLINE_FUNCTION void operator()(int i, double& e) const {
    if (skipping && skip(i)) return;
    double v2 = 0.0, w2 = 0.0;
    for (int k = 0; k < Dim; ++k) v2 += v(i, k) * v(i, k);
    for (int k = 0; k < kSpinDim<Dim>; ++k) w2 += omega(i, k) * omega(i, k);
    e += 0.5 * mass(i) * v2 + 0.5 * inertia(i) * w2;
  }
};

}  // namespace

template <int Dim>
void kinetic_energy(const Particles<Dim>& p, const Kokkos::View<double>& sum, const Kokkos::View<unsigned char*>& skip) {
  Kokkos::parallel_reduce("kinetic_energy", p.count, KineticEnergy<Dim>(p, skip), sum);
}

template <int Dim>
double kinetic_energy(const Particles<Dim>& p, const Kokkos::View<unsigned char*>& skip) {
  double e = 0.0;
  reduce_to_host("kinetic_energy", p.count, KineticEnergy<Dim>(p, skip), e);
  return e;
}

template void gather_contact_forces<2>(const Particles<2>&, const ContactStore<2>&, const Vec<2>&);
template void gather_contact_forces<3>(const Particles<3>&, const ContactStore<3>&, const Vec<3>&);
template void half_kick<2>(const Particles<2>&, double, double, bool, const Kokkos::View<double>&,
                           const Kokkos::View<unsigned char*>&);
template void half_kick<3>(const Particles<3>&, double, double, bool, const Kokkos::View<double>&,
                           const Kokkos::View<unsigned char*>&);
template void kinetic_energy<2>(const Particles<2>&, const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);
template void kinetic_energy<3>(const Particles<3>&, const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);
template double kinetic_energy<2>(const Particles<2>&, const Kokkos::View<unsigned char*>&);
template double kinetic_energy<3>(const Particles<3>&, const Kokkos::View<unsigned char*>&);

}  // namespace fjdem
