// What the membrane's exchange with the particles did: copies, rebuilds, sub-steps and times.
#pragma once

namespace fjdem {

struct MembraneCounters {
  long coupling_steps = 0;
  long uploads = 0;         // host->device copies of node positions and velocities
  long downloads = 0;       // device->host copies of nodal forces
  long rebuilds = 0;        // rebuilds of the candidate lists
  long rebuild_copies = 0;  // copies those made (facet bins up, counts and flags down)
  long substeps = 0;        // FEM sub-steps in all
  double mass_scale = 1.0;  // largest node mass / its physical mass (docs/membrane.md)
  // Wall-clock seconds (kernels fenced): FEM, facet contacts, gather + copies, rebuilds.
  double seconds_fem = 0, seconds_contact = 0, seconds_exchange = 0, seconds_rebuild = 0;
  double seconds() const { return seconds_fem + seconds_contact + seconds_exchange + seconds_rebuild; }
};

}  // namespace fjdem
