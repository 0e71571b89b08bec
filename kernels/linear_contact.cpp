// The linear contact kernel (kernels/linear_contact.hpp), compiled once for Dim = 2 and 3.
#include "kernels/linear_contact.hpp"

namespace fjdem {

template <int Dim>
void compute_linear_contacts(const Particles<Dim>& p, const ContactStore<Dim>& s, const ContactLaw& law, double dt,
                             const Kokkos::View<double>& dissipated, const Kokkos::View<unsigned char*>& skip) {
  const bool skipping = skip.extent(0) > 0;
  auto x = p.x; auto v = p.v; auto omega = p.omega; auto radius = p.radius; auto mass = p.mass;
  auto first = s.first; auto second = s.second; auto shear = s.shear_force;
  auto force = s.force_on_second; auto m_first = s.moment_on_first; auto m_second = s.moment_on_second;
  auto energy = s.elastic_energy; auto touching = s.touching;
  Kokkos::parallel_reduce("linear_contacts", s.count, KOKKOS_LAMBDA(int c, double& lost) {
    const int a = first(c), b = second(c);
    const Vec<Dim> xa = load<Dim>(x, a), xb = load<Dim>(x, b);
    const auto g = pair_geometry<Dim>(xa, load<Dim>(v, a), load<kSpinDim<Dim>>(omega, a), radius(a),
                                      xb, load<Dim>(v, b), load<kSpinDim<Dim>>(omega, b), radius(b));
    Vec<Dim> fs = load<Dim>(shear, c);
    const auto f = linear_pair_force<Dim>(g, xa, radius(a), mass(a), xb, radius(b), mass(b), law, dt, fs);
    store<Dim>(shear, c, fs);
    store<Dim>(force, c, f.contact.on_b);
    store<kSpinDim<Dim>>(m_first, c, f.moment_on_a);
    store<kSpinDim<Dim>>(m_second, c, f.moment_on_b);
    energy(c) = f.contact.elastic_energy;
    touching(c) = f.contact.touching ? 1 : 0;
    if (!(skipping && skip(a))) lost += f.contact.dissipated;
  }, dissipated);
}

template void compute_linear_contacts<2>(const Particles<2>&, const ContactStore<2>&, const ContactLaw&, double,
                                         const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);
template void compute_linear_contacts<3>(const Particles<3>&, const ContactStore<3>&, const ContactLaw&, double,
                                         const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);

}  // namespace fjdem
