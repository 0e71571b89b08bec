// Particle data: one Kokkos View per field (structure of arrays). 2D disks have unit thickness.
#pragma once
#include <Kokkos_Core.hpp>
#include <vector>

#include "core/transfer.hpp"
#include "core/vec.hpp"

namespace fjdem {

constexpr double kPi = 3.14159265358979323846;

template <int Dim>
KOKKOS_INLINE_FUNCTION double particle_volume(double radius) {
  if constexpr (Dim == 2) return kPi * radius * radius;  // unit thickness
  else return 4.0 / 3.0 * kPi * radius * radius * radius;
}

// Moment of inertia about a centroidal axis: disk 1/2 m r^2, sphere 2/5 m r^2.
template <int Dim>
KOKKOS_INLINE_FUNCTION double particle_inertia(double mass, double radius) {
  return (Dim == 2 ? 0.5 : 0.4) * mass * radius * radius;
}

// Bits of Particles::fixed.
constexpr int kFixVelocity = 1, kFixSpin = 2;

template <int Dim>
struct Particles {
  using Vectors = Kokkos::View<double* [Dim]>;
  using Spins = Kokkos::View<double* [kSpinDim<Dim>]>;
  using Scalars = Kokkos::View<double*>;

  int count = 0;
  Vectors x, v, force;    // m, m/s, N
  Spins omega, moment;    // rad/s, N m
  Scalars radius, mass, inertia;  // m, kg, kg m^2
  Kokkos::View<int*> fixed;       // kFixVelocity | kFixSpin: kept as prescribed, forces do not change them

  Particles() = default;
  explicit Particles(int n)
      : count(n),
        x("x", n), v("v", n), force("force", n),
        omega("omega", n), moment("moment", n),
        radius("radius", n), mass("mass", n), inertia("inertia", n), fixed("fixed", n) {}

  // Every field by its name, once (Cabana's member list): checkpoints save and load this list,
  // frames pick from it by name. Self is Particles or const Particles; visit(name, view).
  template <class Self, class Visit>
  static void visit_fields(Self& p, Visit&& visit) {
    visit_together(visit, p);
  }
  // The same field of several Particles at once: visit(name, p.field...).
  template <class Visit, class... Self>
  static void visit_together(Visit&& visit, Self&... p) {
    visit("x", p.x...);
    visit("v", p.v...);
    visit("force", p.force...);
    visit("omega", p.omega...);
    visit("moment", p.moment...);
    visit("radius", p.radius...);
    visit("mass", p.mass...);
    visit("inertia", p.inertia...);
    visit("fixed", p.fixed...);
  }
};

// Rows to_rows[r] of every field of `to` become rows from_rows[r] of `from` (host loop).
template <int Dim>
void copy_particle_rows(const Particles<Dim>& from, const std::vector<int>& from_rows, Particles<Dim>& to,
                        const std::vector<int>& to_rows) {
  Particles<Dim>::visit_together([&](const char*, const auto& a, auto& b) { copy_rows(a, from_rows, b, to_rows); },
                                 from, to);
}

// A copy with Views of its own (a Simulation shares the Views it is given and moves them on).
template <int Dim>
Particles<Dim> copy_of(const Particles<Dim>& p) {
  Particles<Dim> q(p.count);
  Particles<Dim>::visit_together([](const char*, const auto& a, auto& b) { Kokkos::deep_copy(b, a); }, p, q);
  return q;
}

// Fills mass and inertia from radius and density.
template <int Dim>
void assign_mass(const Particles<Dim>& p, double density) {
  auto radius = p.radius;
  auto mass = p.mass;
  auto inertia = p.inertia;
  Kokkos::parallel_for("assign_mass", p.count, KOKKOS_LAMBDA(int i) {
    mass(i) = density * particle_volume<Dim>(radius(i));
    inertia(i) = particle_inertia<Dim>(mass(i), radius(i));
  });
}

// The mean radius, summed on the host in index order: the same bits on every backend and thread
// count, because settings derived from it (the default Verlet skin) decide whether a checkpoint
// fits the run that restarts from it.
template <int Dim>
double mean_radius(const Particles<Dim>& p) {
  const auto radius = mirror_on_host(p.radius);
  double sum = 0.0;
  for (int i = 0; i < p.count; ++i) sum += radius(i);
  return sum / p.count;
}

}  // namespace fjdem
