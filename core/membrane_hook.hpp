// How a deformable surface (the FEM membrane of coupling/) joins the time loop without the loop
// knowing it: Simulation holds one MembraneHook and calls it at fixed points of a step. Its
// facets act on the particles like a wall; their sums take the wall slot after the walls.
#pragma once
#include "core/contacts.hpp"
#include "core/particles.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/walls.hpp"

namespace fjdem {

class StateWriter;  // core/state_archive.hpp
class StateReader;

template <int Dim>
class MembraneHook {
 public:
  virtual ~MembraneHook() = default;
  // Once, when attached: the first candidate lists.
  virtual void attach(const Particles<Dim>& p, double skin) = 0;
  // In this order within a step: advance (after the drift), then add_forces (with the walls).
  virtual void advance(const Particles<Dim>& p, const WallSet<Dim>& walls, double dt, bool particles_rebuilt) = 0;
  virtual void add_forces(const Particles<Dim>& p, const ContactLaw& law, double dt, const WallPartials& partials,
                          int slot) = 0;
  // The critical step of the particles it touches; the loop takes the smaller of this and its own.
  virtual double particle_critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                             const WallSet<Dim>& walls, const ContactLaw& law,
                                             double reach) const = 0;
  // After every time-step change.
  virtual void set_time_step(double dt, const ContactLaw& law) = 0;
  virtual void save_checkpoint(StateWriter& w) const = 0;
  virtual void load_checkpoint(StateReader& r) = 0;
};

}  // namespace fjdem
