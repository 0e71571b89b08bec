// The time loop: one velocity-Verlet step over particles, contacts and walls.
#pragma once
#include <array>
#include <vector>

#include "contacts.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/neighbor_search.hpp"
#include "kernels/walls.hpp"
#include "particles.hpp"

namespace fjdem {

struct SimulationConfig {
  ContactLaw law;                 // unbonded contacts (particles and walls)
  double local_damping = 0.0;     // Cundall alpha
  double skin = 0.0;              // m, Verlet skin; 0 = 0.2 x the mean radius
  double range = 0.0;             // m, largest gap at which contacts still act
  double safety = 0.8;            // dt = safety * critical
  double fixed_dt = 0.0;          // s, 0 = automatic
  bool force_dt = false;          // run a fixed dt above the critical one
  std::array<double, 3> gravity{0.0, 0.0, 0.0};
  // Particles outside this box (m) have escaped; the run stops. Zero size = no check.
  std::array<double, 3> bounds_lo{0.0, 0.0, 0.0}, bounds_hi{0.0, 0.0, 0.0};
};

// What each wall feels from the particles, summed over them (on the particles: sign as given).
template <int Dim>
struct WallLoad {
  Vec<Dim> force = Vec<Dim>::zero();  // N, force of the wall on the particles
  double normal_force = 0.0;          // N, its component along the wall normal (> 0 pushing)
  double stiffness = 0.0;             // N/m, sum of kn of its contacts
  double elastic = 0.0;               // J
  double power = 0.0;                 // W, force . wall velocity
};

// Energy bookkeeping (J). Balance: kinetic + elastic + dissipated = initial + work in.
struct EnergyBalance {
  double kinetic = 0, elastic = 0;
  double slip_and_viscous = 0;  // lost in contacts, cumulative
  double damping = 0;           // lost to local damping, cumulative (>= 0)
  double wall_work = 0;         // done by walls on the particles, cumulative
  double gravity_work = 0;      // cumulative
  double initial = 0;           // kinetic + elastic at the start
  double stored() const { return kinetic + elastic; }
  // Energy not accounted for.
  double error() const { return stored() + slip_and_viscous + damping - initial - wall_work - gravity_work; }
};

template <int Dim>
class Simulation {
 public:
  Simulation(Particles<Dim> particles, WallSet<Dim> walls, const SimulationConfig& config);

  void step();
  void run(long steps);

  Particles<Dim>& particles() { return particles_; }
  const Particles<Dim>& particles() const { return particles_; }
  // Walls may be moved and given velocities between steps (servo control).
  WallSet<Dim>& walls() { return walls_; }
  const WallSet<Dim>& walls() const { return walls_; }
  const std::vector<WallLoad<Dim>>& wall_loads() const { return wall_loads_; }
  const ContactStore<Dim>& contacts() const { return contacts_; }
  const NeighborSearch<Dim>& neighbors() const { return neighbors_; }
  const SimulationConfig& config() const { return config_; }
  ContactLaw& law() { return config_.law; }

  double dt() const { return dt_; }
  double critical_dt() const { return critical_dt_; }
  long step_count() const { return step_; }
  double time() const { return time_; }

  EnergyBalance energy() const;
  // Mean |unbalanced force| over particles / mean |contact force| over touching contacts.
  double unbalanced_force_ratio() const;
  int touching_contacts() const;
  // Mean contacts per particle (particle-particle, touching).
  double coordination() const;
  // Mean overlap of touching contacts (m).
  double mean_overlap() const;

  // Recomputes the critical time step (after radii or stiffness change) and dt when automatic.
  void update_time_step();
  // Forces at the current state without advancing (e.g. after particles were moved by hand).
  void refresh_forces();

 private:
  void evaluate_forces(double dt);
  void check_bounds() const;

  Particles<Dim> particles_;
  WallSet<Dim> walls_;
  SimulationConfig config_;
  ContactStore<Dim> contacts_;
  NeighborSearch<Dim> neighbors_;
  Kokkos::View<double***> wall_shear_, wall_partial_, wall_block_sums_;
  std::vector<WallLoad<Dim>> wall_loads_;
  EnergyBalance energy_;
  double wall_dissipated_ = 0;  // of the last evaluation
  double dt_ = 0, critical_dt_ = 0, time_ = 0;
  long step_ = 0;
};

// Critical time step of the current neighbour list (spec: flat-joint.md, Time step): the smallest
// over particles of sqrt(m / sum kn) and sqrt(I / sum ks r^2), summing over every listed pair
// (touching or within the skin) and every wall within reach.
template <int Dim>
double critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s, const WallSet<Dim>& walls,
                          const ContactLaw& law, double reach);

extern template class Simulation<2>;
extern template class Simulation<3>;

}  // namespace fjdem
