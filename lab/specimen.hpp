// The specimen's container and its measurements: walls of a rectangle (2D), cylinder or prism
// (3D); stresses on the platens and lateral walls; particles built from a packed specimen.
// Loading axis: y in 2D, z in 3D (the last coordinate). Wall order: 0 bottom platen, 1 top
// platen, then the lateral walls (2D: left, right; cylinder: the cylinder; prism: x-, x+, y-, y+).
#pragma once
#include <string>
#include <vector>

#include "kernels/walls.hpp"
#include "io/output.hpp"
#include "core/particles.hpp"
#include "core/simulation.hpp"

namespace fjdem {

constexpr int kBottomPlaten = 0, kTopPlaten = 1, kFirstLateralWall = 2;

template <int Dim>
WallSet<Dim> container_walls(const std::string& shape, double width, double depth, double height,
                             double platen_friction, double lateral_friction);

// The top platen's speed toward the centre (the loading sets both platens alike), m/s.
template <int Dim>
double platen_speed(const WallSet<Dim>& walls) {
  const auto& top = walls.wall[kTopPlaten];
  return dot(top.velocity, top.normal);
}

// Current size of the specimen from its walls, and the stresses they carry (Pa, compression > 0).
struct SpecimenMeasure {
  double height = 0;          // platen to platen, m
  double lateral_size = 0;    // 2D width, cylinder diameter, prism mean of width and depth, m
  double volume = 0;          // m^3 (2D: area x unit thickness)
  double axial_stress = 0;    // mean of the two platens
  double lateral_stress = 0;  // mean over lateral walls
};

template <int Dim>
SpecimenMeasure measure_specimen(const WallSet<Dim>& walls, const std::vector<WallLoad<Dim>>& loads);

// Servo control (PFC's): each lateral wall (and the platens when platens_too) moves so that its
// force changes per step by gain x its force error against target_stress, capped at max_speed.
template <int Dim>
void servo_walls(WallSet<Dim>& walls, const std::vector<WallLoad<Dim>>& loads, double target_stress, double gain,
                 double dt, double max_speed, bool platens_too);

// Lateral strain of the particle cloud since x_ref, compression positive: the least-squares
// slope of the displacement u_k against x_k for each lateral axis k, averaged over them.
// It needs no wall in contact, so it serves the unconfined test too. With a halo (a rank of a
// model run by several processes), x_ref holds the rank's owned particles (halo->owned_rows())
// and the fit's sums are the whole model's.
template <int Dim>
double particle_lateral_strain(const Particles<Dim>& p, const typename Particles<Dim>::Vectors& x_ref,
                               HaloHook<Dim>* halo = nullptr);

template <int Dim>
Particles<Dim> particles_from_specimen(const SpecimenData& specimen, double density);

template <int Dim>
SpecimenData specimen_from_particles(const Particles<Dim>& particles, const SpecimenData& geometry);

}  // namespace fjdem
