// The critical time step of the particles (spec: flat-joint.md, Time step): per particle,
// sqrt(m / sum kn) and sqrt(I / sum kr), the sums over every listed pair (touching or within the
// skin) and every wall within reach. One stiffness sum, used by the time loop and by the
// membrane's contacts (kernels/membrane_contact.hpp), which add their facets to it.
#pragma once
#include <Kokkos_Core.hpp>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/walls.hpp"

namespace fjdem {

struct ParticleStiffness {
  double normal = 0.0;      // sum kn, N/m
  double rotational = 0.0;  // sum ks r^2 + the interfaces' bending stiffness, N m
};

// Particle i's stiffness from its listed pairs and the walls within `reach` of it: shear springs
// at the contact plus the bending stiffness of the interface, kn sum Ae re^2 = kn A Rbar^2 / 3
// (segment) or / 4 (disk).
template <int Dim>
KOKKOS_INLINE_FUNCTION ParticleStiffness particle_stiffness(int i, const Vec<Dim>& xi,
                                                            const typename Particles<Dim>::Scalars& radius,
                                                            const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                                                            const ContactLaw& law, double reach) {
  ParticleStiffness k;
  for (int e = s.particle_start(i); e < s.particle_start(i + 1); ++e) {
    const int c = s.particle_entries(e) >> 1;
    const double kn = pair_normal_stiffness<Dim>(radius(s.first(c)), radius(s.second(c)), law);
    k.normal += kn;
    const double rbar = law.radius_multiplier * compat::min(radius(s.first(c)), radius(s.second(c)));
    k.rotational += kn / law.stiffness_ratio * radius(i) * radius(i) + kn * rbar * rbar / (Dim == 2 ? 3.0 : 4.0);
  }
  for (int w = 0; w < walls.count; ++w) {
    if (wall_geometry<Dim>(walls.wall[w], xi, radius(i)).gap > reach) continue;
    const double kn = wall_normal_stiffness<Dim>(radius(i), law);
    k.normal += kn;
    k.rotational += kn / law.stiffness_ratio * radius(i) * radius(i);
  }
  return k;
}

// The smaller of the translational and rotational critical steps of one particle.
KOKKOS_INLINE_FUNCTION double particle_critical_step(double mass, double inertia, const ParticleStiffness& k) {
  return compat::min(compat::sqrt(mass / k.normal), compat::sqrt(inertia / k.rotational));
}

// The smallest over particles; a free particle is bounded by the stiffest contact it can make (a
// wall contact).
template <int Dim>
double critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                          const ContactLaw& law, double reach);
extern template double critical_time_step<2>(const Particles<2>&, const ContactStore<2>&, const WallSet<2>&,
                                             const ContactLaw&, double);
extern template double critical_time_step<3>(const Particles<3>&, const ContactStore<3>&, const WallSet<3>&,
                                             const ContactLaw&, double);

}  // namespace fjdem
