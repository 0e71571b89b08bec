// The Brazilian (diametral compression) test: a disc cut from a packed specimen, loaded across a
// diameter between two rigid platens; the indirect tensile strength is 2F / (pi D t) at the peak
// force F (docs/calibration.md, Brazilian test).
//   2D: the disc of diameter D = min(width, height) about the centre of the packed rectangle;
//       t = 1 m (unit thickness).
//   3D: from a packed cylinder (axis z, diameter D = width), the slice of thickness
//       t = min(height, D / 2) about mid-height, turned so that its axis lies along y: the platens
//       then load it along z, the loading axis of lab/specimen.hpp.
// Particles are kept when they lie wholly inside the disc; the platens start touching it.
#pragma once
#include "kernels/walls.hpp"
#include "io/output.hpp"

namespace fjdem {

// The disc: width = D, depth = t (3D), height = its extent along the loading axis (platen to
// platen), shape "disc". Throws InputError for a 3D specimen that is not a cylinder.
SpecimenData brazilian_disc(const SpecimenData& packed);

// Disc thickness t of a disc made by brazilian_disc (1 m in 2D).
double brazilian_thickness(const SpecimenData& disc);

// The two platens at 0 and `height` along the loading axis (walls 0 and 1 of lab/specimen.hpp).
template <int Dim>
WallSet<Dim> brazilian_platens(double height, double platen_friction);

// sigma_t = 2 F / (pi D t), F the platen force (N), D and t in m.
inline double brazilian_tensile_stress(double force, double diameter, double thickness) {
  return 2.0 * force / (3.14159265358979323846 * diameter * thickness);
}

}  // namespace fjdem
