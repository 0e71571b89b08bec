// Velocity Verlet with local (Cundall) damping (spec: flat-joint.md, Damping), and the gather of
// contact forces onto particles.
#pragma once
#include <Kokkos_Core.hpp>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"

namespace fjdem {

// force(i), moment(i) = sum over i's contacts, in the order of the gather list, plus gravity.
template <int Dim>
void gather_contact_forces(const Particles<Dim>& p, const ContactStore<Dim>& s, const Vec<Dim>& gravity);
extern template void gather_contact_forces<2>(const Particles<2>&, const ContactStore<2>&, const Vec<2>&);
extern template void gather_contact_forces<3>(const Particles<3>&, const ContactStore<3>&, const Vec<3>&);

// Cundall damping of one component: -alpha |F| sign(v).
KOKKOS_INLINE_FUNCTION double local_damping(double f, double v, double alpha) {
  return v > 0.0 ? -alpha * compat::fabs(f) : (v < 0.0 ? alpha * compat::fabs(f) : 0.0);
}

// v += dt/2 (F + Fd)/m, omega likewise; if drift, then x += dt v. The work of the damping forces
// (<= 0), for the energy balance, goes to `damping_work` on the device: no read-back.
template <int Dim>
// skip, when given: particles left out of damping_work (a rank's ghosts, core/halo_hook.hpp).
void half_kick(const Particles<Dim>& p, double dt, double alpha, bool drift, const Kokkos::View<double>& damping_work,
               const Kokkos::View<unsigned char*>& skip = Kokkos::View<unsigned char*>());
extern template void half_kick<2>(const Particles<2>&, double, double, bool, const Kokkos::View<double>&,
                                  const Kokkos::View<unsigned char*>&);
extern template void half_kick<3>(const Particles<3>&, double, double, bool, const Kokkos::View<double>&,
                                  const Kokkos::View<unsigned char*>&);

// Translational plus rotational kinetic energy, J: into `sum` on the device, or read back.
// skip, when given: particles left out (a rank's ghosts, core/halo_hook.hpp).
template <int Dim>
void kinetic_energy(const Particles<Dim>& p, const Kokkos::View<double>& sum,
                    const Kokkos::View<unsigned char*>& skip = Kokkos::View<unsigned char*>());
extern template void kinetic_energy<2>(const Particles<2>&, const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);
extern template void kinetic_energy<3>(const Particles<3>&, const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);
template <int Dim>
double kinetic_energy(const Particles<Dim>& p, const Kokkos::View<unsigned char*>& skip = Kokkos::View<unsigned char*>());
extern template double kinetic_energy<2>(const Particles<2>&, const Kokkos::View<unsigned char*>&);
extern template double kinetic_energy<3>(const Particles<3>&, const Kokkos::View<unsigned char*>&);

}  // namespace fjdem
