// The checks across keys that need the model, not only the scene's values: the time step against
// the critical one, the DIC grid against the specimen, the specimen file against the scene.
// `fjdem check` and every run, pack and series make them before any file is written; the checks
// that need only the values are io/scene.cpp's (docs/scene.md, Checks across keys, lists both).
#pragma once
#include "io/scene.hpp"

namespace fjdem {

// Throws InputError naming the key, where it was given, its value and what is allowed.
void check_scene(const Scene& scene);

// An estimate of the critical time step from the smallest radius alone: that particle against one
// wall, the stiffest contact it can make (spec: flat-joint.md, Time step). The run's exact one, from
// the packed specimen's contacts, is smaller where a particle has more than one contact.
template <int Dim>
double estimated_critical_dt(const Scene& scene, double smallest_radius);

}  // namespace fjdem
