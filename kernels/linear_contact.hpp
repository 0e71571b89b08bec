// Linear elastic contact with Coulomb friction and optional viscous dashpots, for unbonded
// contacts between particles and between particles and walls. The normal stiffness is the
// flat-joint one of a full interface (spec: flat-joint.md, Contacts that form later):
// kn = E* A / L with A = 2 Rbar (2D, unit thickness) or pi Rbar^2 (3D), Rbar = lambda min(Ra, Rb).
#pragma once
#include <Kokkos_Core.hpp>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"

namespace fjdem {

struct ContactLaw {
  double modulus = 1e9;             // E*, Pa
  double stiffness_ratio = 1.2;     // kn / ks
  double friction = 0.3;            // mu
  double radius_multiplier = 0.5774;  // lambda
  double damping_ratio = 0.0;       // viscous, fraction of critical
};

template <int Dim>
KOKKOS_INLINE_FUNCTION double interface_area(double interface_radius) {
  if constexpr (Dim == 2) return 2.0 * interface_radius;
  else return kPi * interface_radius * interface_radius;
}

// L = Ra + Rb between particles, R against a wall (spec: flat-joint.md, Stiffness).
template <int Dim>
KOKKOS_INLINE_FUNCTION double pair_normal_stiffness(double ra, double rb, const ContactLaw& law) {
  return law.modulus * interface_area<Dim>(law.radius_multiplier * compat::min(ra, rb)) / (ra + rb);
}
template <int Dim>
KOKKOS_INLINE_FUNCTION double wall_normal_stiffness(double r, const ContactLaw& law) {
  return law.modulus * interface_area<Dim>(law.radius_multiplier * r) / r;
}

// What one contact does in one step.
template <int Dim>
struct ContactForce {
  Vec<Dim> on_b;             // force on body b, N (a gets the opposite)
  double normal_stiffness;   // kn, N/m, 0 when not touching
  double elastic_energy;     // J stored now
  double dissipated;         // J lost this step to slip, dashpots and shear springs let go
  bool touching;
};

// The law at one contact: n points from a to b, gap < 0 is overlap, du is the velocity of b
// relative to a at the contact point. shear_force (on b) is the history, updated in place.
// `mass` is the effective mass for the dashpots.
template <int Dim>
KOKKOS_INLINE_FUNCTION ContactForce<Dim> linear_contact_law(const Vec<Dim>& n, double gap, const Vec<Dim>& du,
                                                            double kn, double mass, const ContactLaw& law,
                                                            double dt, Vec<Dim>& shear_force) {
  ContactForce<Dim> out{Vec<Dim>::zero(), 0.0, 0.0, 0.0, false};
  // Most listed pairs are apart with no spring to let go: they skip the kinematics below.
  if (gap >= 0.0 && dot(shear_force, shear_force) == 0.0) {
    shear_force = Vec<Dim>::zero();
    return out;
  }
  const double ks = kn / law.stiffness_ratio;

  // Keep the shear force in the current tangent plane, with its magnitude.
  const Vec<Dim> old_force = shear_force;
  const double old_magnitude = norm(old_force);
  Vec<Dim> fs = old_force - dot(old_force, n) * n;
  const double projected = norm(fs);
  if (projected > 0.0) fs = (old_magnitude / projected) * fs;

  const double du_n = dot(du, n);
  const Vec<Dim> du_t = du - du_n * n;
  const Vec<Dim> shear_step = dt * du_t;
  const Vec<Dim> fs_start = fs;
  if (gap >= 0.0) {
    // The shear spring lets go (as in PFC): the energy it held, counted as elastic the step
    // before, is lost. Booked like slip below, with the force falling to zero over the step.
    if (old_magnitude > 0.0) out.dissipated = -0.5 * dot(fs_start, shear_step) + 0.5 * dot(fs_start, fs_start) / ks;
    shear_force = Vec<Dim>::zero();
    return out;
  }
  const double normal_force = -kn * gap;  // compression, pushes b along n
  fs -= ks * shear_step;
  const double limit = law.friction * normal_force;
  const double magnitude = norm(fs);
  if (magnitude > limit) fs = (magnitude > 0.0 ? limit / magnitude : 0.0) * fs;
  // Slip loss: work done on the spring minus the change of its stored energy.
  const double work_in = -0.5 * dot(fs_start + fs, shear_step);
  const double slip_loss = work_in - 0.5 * (dot(fs, fs) - dot(fs_start, fs_start)) / ks;
  shear_force = fs;

  out.on_b = normal_force * n + fs;
  out.normal_stiffness = kn;
  out.elastic_energy = 0.5 * kn * gap * gap + 0.5 * dot(fs, fs) / ks;
  out.dissipated = slip_loss;
  out.touching = true;
  if (law.damping_ratio > 0.0) {
    const double cn = 2.0 * law.damping_ratio * compat::sqrt(mass * kn);
    const double cs = 2.0 * law.damping_ratio * compat::sqrt(mass * ks);
    out.on_b -= cn * du_n * n + cs * du_t;
    out.dissipated += (cn * du_n * du_n + cs * dot(du_t, du_t)) * dt;
  }
  return out;
}

// The contact point and relative velocity of two spheres/disks.
template <int Dim>
struct PairGeometry {
  Vec<Dim> normal;  // from a to b
  double gap;       // surface gap, < 0 overlap
  Vec<Dim> point;   // middle of the gap on the line of centres
  Vec<Dim> relative_velocity;  // of b w.r.t. a at the point
};

template <int Dim>
KOKKOS_INLINE_FUNCTION PairGeometry<Dim> pair_geometry(const Vec<Dim>& xa, const Vec<Dim>& va, const Spin<Dim>& wa, double ra,
                                                       const Vec<Dim>& xb, const Vec<Dim>& vb, const Spin<Dim>& wb, double rb) {
  PairGeometry<Dim> g;
  const Vec<Dim> d = xb - xa;
  const double dist = norm(d);
  g.normal = (1.0 / dist) * d;
  g.gap = dist - ra - rb;
  g.point = xa + (ra + 0.5 * g.gap) * g.normal;
  g.relative_velocity = (vb + cross(wb, g.point - xb)) - (va + cross(wa, g.point - xa));
  return g;
}

// The linear law between two particles, with the moments about their centres.
template <int Dim>
struct PairForce {
  ContactForce<Dim> contact;
  Spin<Dim> moment_on_a, moment_on_b;
};

template <int Dim>
KOKKOS_INLINE_FUNCTION PairForce<Dim> linear_pair_force(const PairGeometry<Dim>& g, const Vec<Dim>& xa, double ra,
                                                        double ma, const Vec<Dim>& xb, double rb, double mb,
                                                        const ContactLaw& law, double dt, Vec<Dim>& shear_force) {
  const double kn = pair_normal_stiffness<Dim>(ra, rb, law);
  PairForce<Dim> out;
  out.contact = linear_contact_law<Dim>(g.normal, g.gap, g.relative_velocity, kn, ma * mb / (ma + mb), law, dt, shear_force);
  out.moment_on_a = cross(g.point - xa, -out.contact.on_b);
  out.moment_on_b = cross(g.point - xb, out.contact.on_b);
  return out;
}

// Forces of every listed pair; the dissipation of this evaluation goes to `lost` on the device.
// skip, when given: particles whose pairs (as first particle) are left out of `lost` (a rank's ghosts).
template <int Dim>
void compute_linear_contacts(const Particles<Dim>& p, const ContactStore<Dim>& s, const ContactLaw& law, double dt,
                             const Kokkos::View<double>& lost,
                             const Kokkos::View<unsigned char*>& skip = Kokkos::View<unsigned char*>());
extern template void compute_linear_contacts<2>(const Particles<2>&, const ContactStore<2>&, const ContactLaw&, double,
                                                const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);
extern template void compute_linear_contacts<3>(const Particles<3>&, const ContactStore<3>&, const ContactLaw&, double,
                                                const Kokkos::View<double>&, const Kokkos::View<unsigned char*>&);

}  // namespace fjdem
