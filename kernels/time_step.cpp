// The critical time step (kernels/time_step.hpp), compiled once for Dim = 2 and 3.
#include "kernels/time_step.hpp"

#include "core/transfer.hpp"

namespace fjdem {

template <int Dim>
double critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                          const ContactLaw& law, double reach) {
  auto x = p.x; auto radius = p.radius; auto mass = p.mass; auto inertia = p.inertia;
  double smallest = 1e300;
  reduce_to_host("critical_time_step", p.count, KOKKOS_LAMBDA(int i, double& m) {
    ParticleStiffness k = particle_stiffness<Dim>(i, load<Dim>(x, i), radius, s, walls, law, reach);
    const double k_free = wall_normal_stiffness<Dim>(radius(i), law);
    k.normal = compat::max(k.normal, k_free);
    k.rotational = compat::max(k.rotational, k_free / law.stiffness_ratio * radius(i) * radius(i));
    const double dt_i = particle_critical_step(mass(i), inertia(i), k);
    if (dt_i < m) m = dt_i;
  }, Kokkos::Min<double>(smallest));
  return smallest;
}

template double critical_time_step<2>(const Particles<2>&, const ContactStore<2>&, const WallSet<2>&,
                                      const ContactLaw&, double);
template double critical_time_step<3>(const Particles<3>&, const ContactStore<3>&, const WallSet<3>&,
                                      const ContactLaw&, double);

}  // namespace fjdem
