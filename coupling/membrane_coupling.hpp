// The exchange between the host FEM membrane and the device particles (spec: membrane-and-dic.md,
// Wall coupling). Each coupling step (every `interval` DEM steps):
//   1. the FEM advances over the steps since the last coupling step with the nodal contact
//      forces of that step plus the pressure, in its own sub-steps (coupling/membrane.hpp);
//   2. the new node positions and velocities go to the device: one host->device copy;
//   3. the facet forces on the particles are computed every DEM step (kernels/membrane_contact.hpp);
//      on a coupling step they are also gathered per node and read back: one device->host copy.
// Both copies are counted (counters()). Simulation owns one of these only when the scene has a
// membrane; docs/membrane.md says more.
#pragma once
#include <Kokkos_Core.hpp>
#include <vector>

#include "core/contacts.hpp"
#include "core/membrane_hook.hpp"
#include "core/particles.hpp"
#include "kernels/membrane_contact.hpp"
#include "kernels/walls.hpp"
#include "coupling/membrane.hpp"
#include "coupling/membrane_counters.hpp"

namespace fjdem {

struct MembraneCouplingConfig {
  double pressure = 0.0;           // Pa, the confining pressure on the membrane
  double contact_stiffness = 0.0;  // N/m; 0: that of a rigid wall, E* pi (lambda R)^2 / R
  double friction = 0.0;           // mu between particles and membrane
  int interval = 1;                // DEM steps per coupling step
};

template <int Dim>
class MembraneCoupling final : public MembraneHook<Dim> {
 public:
  using Points = typename Membrane<Dim>::Points;

  MembraneCoupling(const Membrane<Dim>& membrane, const MembraneCouplingConfig& config);

  // Called by Simulation, in this order within a step: advance, add_forces.
  // First candidate lists; nodal forces are gathered at the next add_forces.
  void attach(const Particles<Dim>& p, double skin) override;
  void advance(const Particles<Dim>& p, const WallSet<Dim>& walls, double dt, bool particles_rebuilt) override;
  void add_forces(const Particles<Dim>& p, const ContactLaw& law, double dt, const WallPartials& partials,
                  int slot) override;
  // The critical step of the particles near the membrane (kernels/membrane_contact.hpp).
  double particle_critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                                     const ContactLaw& law, double reach) const override;
  // Node masses raised so that a node on its particle contacts is stable over a coupling step
  // of interval x dt, and the damping coefficient that goes with them.
  void set_time_step(double dt, const ContactLaw& law) override;

  Membrane<Dim>& membrane() { return membrane_; }
  const Membrane<Dim>& membrane() const { return membrane_; }
  const MembraneCouplingConfig& config() const { return config_; }
  const MembraneCounters& counters() const { return counters_; }
  // The nodal forces of the last coupling step: the particles' forces on the membrane, N.
  const Points& nodal_contact_force() const { return nodal_force_; }
  const MembraneFacets<Dim>& facets() const { return facets_; }

  // The FEM state, the device candidate lists with their shear history, and the exchange's own
  // state (io/checkpoint.hpp); loading follows attach() on the same specimen.
  void save_checkpoint(StateWriter& w) const override;
  void load_checkpoint(StateReader& r) override;

  // Mean over the node rows of the enclosed cross-section (3D, m^2) or of the width (2D, m).
  double cross_section() const;
  // Current area of the membrane (m^2; 2D: length x unit thickness).
  double lateral_area() const;

 private:
  void upload();
  void rebuild(const Particles<Dim>& p);

  Membrane<Dim> membrane_;
  MembraneCouplingConfig config_;
  MembraneFacets<Dim> facets_;
  Kokkos::View<double**>::HostMirror state_host_;
  Kokkos::View<double**>::HostMirror force_host_;
  Points nodal_force_, x_at_rebuild_, x_at_coupling_;
  std::vector<std::vector<int>> rows_;  // node indices of each row, in mesh order
  MembraneCounters counters_;
  double skin_ = 0, largest_radius_ = 0, mean_radius_ = 0;
  double pending_dt_ = 0;
  int steps_since_coupling_ = 0;
  bool gather_due_ = true;
};

// The specimen's measures when the membrane holds its lateral surface: height from the platens,
// area from the membrane's cross-section, axial stress on the platens, lateral stress the mean
// pressure of the membrane on the particles (normal contact force / membrane area).
extern template class MembraneCoupling<2>;
extern template class MembraneCoupling<3>;

}  // namespace fjdem
