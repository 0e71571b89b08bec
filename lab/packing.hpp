// Specimen packing by radius expansion (spec: specimen-and-loading.md, Specimen generation):
// radii uniform in [Rmin, Rmax] drawn until the solid volume matches the target porosity, placed
// at random at a reduced size inside frictionless rigid walls, grown to full size, and relaxed
// until the unbalanced-force ratio is small. Seeded and bit-reproducible on one backend.
#pragma once
#include "io/output.hpp"
#include "lab/progress.hpp"
#include "io/scene.hpp"

namespace fjdem {

template <int Dim>
SpecimenData pack_specimen(const Scene& scene, Progress& progress);

// Number of particles and their radii for a scene (the first stage of packing).
std::vector<double> draw_radii(const Scene& scene);

// The particles of `specimen` (centres and radii together) in the order of a Morton (Z-order)
// curve through their bounding box, so that particles close in space are close in memory: a
// contact's two particles and a particle's neighbours then share cache lines. Ties keep their
// order, so the result depends only on the positions.
void sort_along_space_filling_curve(SpecimenData& specimen);

}  // namespace fjdem
