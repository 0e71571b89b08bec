// The time loop: one velocity-Verlet step over particles, contacts and walls.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/contacts.hpp"
#include "core/halo_hook.hpp"
#include "core/membrane_hook.hpp"
#include "core/particles.hpp"
#include "kernels/acoustic_emission.hpp"
#include "kernels/flat_joint.hpp"
#include "kernels/linear_contact.hpp"
#include "kernels/neighbor_search.hpp"
#include "kernels/walls.hpp"

namespace fjdem {

class StateWriter;  // core/state_archive.hpp
class StateReader;

constexpr double kDefaultSkinRadii = 0.2;  // the Verlet skin when none is given, in mean radii

struct SimulationConfig {
  ContactLaw law;                 // unbonded contacts (particles and walls)
  double local_damping = 0.0;     // Cundall alpha
  double skin = 0.0;              // m, Verlet skin; 0 = kDefaultSkinRadii x the mean radius
  double range = 0.0;             // m, largest gap at which contacts still act
  double safety = 0.8;            // dt = safety * critical
  double fixed_dt = 0.0;          // s, 0 = automatic
  bool force_dt = false;          // run a fixed dt above the critical one
  std::array<double, 3> gravity{0.0, 0.0, 0.0};
  bool flat_joints = false;        // joints where installed (install_flat_joints), linear elsewhere
  FlatJointLaw joint_law;
  int crack_capacity = 1 << 16;   // crack records between two drains
  bool acoustic_emission = false;  // moment-tensor events from the cracks (needs flat_joints)
  AeParams ae;
  // Particles outside this box (m) have escaped; the run stops. Zero size = no check.
  std::array<double, 3> bounds_lo{0.0, 0.0, 0.0}, bounds_hi{0.0, 0.0, 0.0};
  // Every this many steps (and at each neighbour-list rebuild) the particle state is scanned for
  // NaN/Inf and escapes, and the kinetic energy compared with the energy put in (docs/checkpoint.md,
  // Faults). 0 = only at rebuilds.
  int fault_check_interval = 10;
  // Kinetic energy above this multiple of the energy put in (initial + work of walls and
  // gravity) is a blow-up; 0 = no such check (packing, whose radius growth does unbooked work).
  double kinetic_energy_factor = 0.0;
  // Every fault_check_interval steps, an energy-balance residual |EnergyBalance::error()| above
  // this fraction of the energy that went through the run (max of initial + |work of walls and
  // gravity| and the stored energy) is energy made or lost by the integration; 0 = no such check.
  double energy_error_limit = 0.0;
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
  double bond_breakage = 0;     // elastic energy released by broken joint elements, cumulative
  double wall_work = 0;         // done by walls on the particles, cumulative
  double gravity_work = 0;      // cumulative
  double initial = 0;           // kinetic + elastic at the start
  double stored() const { return kinetic + elastic; }
  // Energy not accounted for.
  double error() const {
    return stored() + slip_and_viscous + damping + bond_breakage - initial - wall_work - gravity_work;
  }
};

// How flat joints are installed on a packed specimen (spec: flat-joint.md, Installation).
struct JointInstallation {
  double installation_gap = 0;  // m, pairs with a surface gap below this get a joint
  double bonded_fraction = 1;   // phi_B, probability that a joint is bonded
  double initial_gap = 0;       // m, g0 of the elements of unbonded joints
  bool slit = false;            // unbonded joints slit (gap 0) instead of gapped
  bool per_element = false;     // phi_B is the probability of each element, not of each joint
  std::uint64_t seed = 1;
};

// One micro-crack, as drained from the device.
struct Crack {
  long step;
  double time;
  int type;  // CrackType
  double position[3];
  int first, second, element;
};

// What a step sums on the device (core/simulation.cpp). The host reads it only when asked
// (energy(), wall_loads(), membrane_load(), checkpoints), so a step needs no read-back for it.
struct StepTallies {
  enum : int { kDamping = 0, kSlipAndViscous, kBondBreakage, kWallWork, kCount };
  Kokkos::View<double[kCount]> energy{"energy_tallies"};   // cumulative, J (EnergyBalance's fields)
  Kokkos::View<double> kick_work[2] = {Kokkos::View<double>("kick_work_0"), Kokkos::View<double>("kick_work_1")};
  Kokkos::View<double> linear_lost{"linear_lost"};          // of the last force evaluation, J
  Kokkos::View<DissipationSums> joint_lost{"joint_lost"};   // of the last force evaluation
  // Wall sums (slot * WallColumn::kCount + column) of the last force evaluation and of the one
  // before it: the trapezoid of the wall work needs both.
  Kokkos::View<double*> wall_sums, previous_wall_sums;
  // Host values of `energy` (in its order) into the balance's fields.
  static void into_balance(const double* tallies, EnergyBalance& e) {
    e.damping = tallies[kDamping];
    e.slip_and_viscous = tallies[kSlipAndViscous];
    e.bond_breakage = tallies[kBondBreakage];
    e.wall_work = tallies[kWallWork];
  }
};

// What the host reads of a step, in one copy after its drift (Simulation::begin_step): the
// excursion that decides a neighbour rebuild, the wall sums of the last force evaluation (the
// loads a servo steers by), gravity's power, and the findings of the fault check launched at the
// end of the step before (Simulation::launch_checks).
template <int Dim>
struct StepReport {
  double excursion;      // m, largest particle excursion since the neighbour build
  double gravity_power;  // W, at the drift's velocities (0 without gravity)
  double wall_sums[kMaxWalls * WallColumn<Dim>::kCount];
  // The fault check:
  long fault;              // first failing quantity * particles + particle (Min's identity: none)
  double fault_state[12];  // that particle's x, v, omega and force, 3 slots each
  double kinetic;          // J
  double fastest_speed2;   // (m/s)^2 of the fastest particle, its index and position
  int fastest;
  double fastest_x[3];
  double elastic;          // J, stored in the contacts (the walls' is in wall_sums)
  double energy[StepTallies::kCount];
};

struct JointCounts {
  int joints = 0;            // contacts carrying a flat joint
  int bonded_joints = 0;     // joints with at least one bonded element
  long bonded_elements = 0;  // intact bonds
};

template <int Dim>
class Simulation {
 public:
  // halo: this process's part of a model run by several (core/halo_hook.hpp); null for one process.
  // With a halo, config.skin must be given (the default follows the local mean radius).
  Simulation(Particles<Dim> particles, WallSet<Dim> walls, const SimulationConfig& config,
             std::shared_ptr<HaloHook<Dim>> halo = nullptr);

  // One step is begin_step() then finish_step(). Between the two, the particles have drifted and
  // the host holds the loads of the last force evaluation (wall_loads(), read with the step's
  // one copy to the host), so a servo may set wall velocities there without a read-back of its own.
  void step() {
    begin_step();
    finish_step();
  }
  void begin_step();
  void finish_step();
  void run(long steps);
  // Reads and judges the fault check launched at the end of the last step if the next step has
  // not read it yet (it throws a RuntimeError on a fault): before anything is saved or written
  // from the state. Queries of energies and loads do it themselves.
  void settle_checks() const;

  // With a halo the rank's particles, owned and ghosts; a rebuild can replace them.
  Particles<Dim>& particles() { return particles_; }
  const Particles<Dim>& particles() const { return particles_; }
  // The halo of a rank of a model run by several processes; null in one process.
  HaloHook<Dim>* halo() const { return halo_.get(); }
  // Walls may be moved and given velocities between steps (servo control).
  WallSet<Dim>& walls() { return walls_; }
  const WallSet<Dim>& walls() const { return walls_; }
  // The sums of the last force evaluation (read back from the device on first use after a step).
  const std::vector<WallLoad<Dim>>& wall_loads() const {
    sync_loads();
    return wall_loads_;
  }
  // A membrane around the specimen (core/membrane_hook.hpp; the FEM one is
  // coupling/membrane_coupling.hpp), when attached: its facets act on the particles like a wall
  // (their sums in membrane_load(); its work, elastic energy and losses join wall_work, elastic
  // and slip_and_viscous of the energy balance).
  void attach_membrane(std::shared_ptr<MembraneHook<Dim>> membrane);
  bool has_membrane() const { return membrane_ != nullptr; }
  const WallLoad<Dim>& membrane_load() const {
    sync_loads();
    return membrane_load_;
  }
  const ContactStore<Dim>& contacts() const { return contacts_; }
  // Flat-joint state per contact (empty Views when flat joints are off).
  const FlatJointStore<Dim>& joints() const { return joints_; }
  const NeighborSearch<Dim>& neighbors() const { return neighbors_; }
  const SimulationConfig& config() const { return config_; }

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

  // Installs flat joints on the current contacts; returns how many.
  JointCounts install_flat_joints(const JointInstallation& how);
  JointCounts joint_counts() const;
  // The cracks since the last drain, sorted by step, then particles and element (deterministic).
  std::vector<Crack> drain_cracks();
  bool has_acoustic_emission() const { return ae_.has_value(); }
  // Acoustic-emission events whose window has closed (with `all`, every open one too), in
  // creation order. Empty without acoustic emission.
  std::vector<AeEventRecord> drain_ae_events(bool all = false);
  // The most acoustic-emission events held on the device at once so far (0 without AE).
  int ae_peak_events_held() const { return ae_ ? ae_->peak_held() : 0; }

  // Recomputes the critical time step (after radii or stiffness change) and dt when automatic.
  void update_time_step();

  // The whole state of the time loop into / from a checkpoint (io/checkpoint.hpp, layout in
  // docs/checkpoint.md). load_state needs a simulation built from the same scene and specimen.
  void save_state(StateWriter& w) const;
  void load_state(StateReader& r);

  // NaN/Inf in the particle state, escaped particles, kinetic-energy blow-up: throws a
  // RuntimeError naming the particle, the step and the quantity.
  void check_state() const;
  // Launches those checks (and the energy balance's sums, with `energy_balance`) into the step
  // report on the device; the next read of the report judges them. (Public only because nvcc
  // does not allow device lambdas in private member functions, as below.)
  void launch_checks(bool energy_balance) const;
  void assemble_report(bool gravity) const;
  // The energy tallies and wall sums onto the device / the host (public only for nvcc, as above).
  void tally_forces(int slots);
  void tally_step(double dt);
  // Joints of the list whose first particle this process owns (all of them in one process);
  // public only for nvcc, as above.
  int counted_joints() const;

 private:
  // Host copies of the device tallies, made when something asks for them.
  void sync_energy() const;
  void sync_loads() const;
  // The joints' elastic energies into contacts_.elastic_energy, if the forces changed since.
  void refresh_joint_energies() const;
  int wall_slots() const { return walls_.count + (membrane_ ? 1 : 0); }
  // A rank's ghosts (core/halo_hook.hpp), left out of its sums; empty in one process.
  Kokkos::View<unsigned char*> ghosts() const {
    return halo_ ? halo_->ghosts() : Kokkos::View<unsigned char*>();
  }
  void evaluate_forces(double dt);
  // joints_before: the joints counted before the list was rebuilt (counted_joints()).
  void after_rebuild(int joints_before);
  // With a halo, at a rebuild: the particles the halo chose take the place of the old ones, and
  // every per-particle array and the old contact list are renumbered to them (contact_origin_).
  void adopt_particles(typename HaloHook<Dim>::Regathered regathered);
  // The crack records on the device onto `out` (with a halo: the owned ones, in global ids), and
  // the buffer emptied; false when it held none.
  bool take_cracks(std::vector<Crack>& out);
  // With a halo: the wall sums of the whole model, from every rank's owned particles.
  void sum_walls_over_ranks(int slots);
  bool gravity_on() const {
    bool on = false;
    for (int k = 0; k < Dim; ++k) on |= config_.gravity[k] != 0.0;
    return on;
  }
  // The step report onto the host (one copy); judges a pending fault check.
  void read_report() const;
  // Throws on what the report's fault check found; the energy balance (energy_error_limit) only
  // at the end of a step, where the balance closes.
  void judge_checks(const StepReport<Dim>& r, bool kinetic, bool energy_balance) const;
  void loads_from(const double* sums) const;
  std::string fault_steps() const;

  Particles<Dim> particles_;
  WallSet<Dim> walls_;
  SimulationConfig config_;
  ContactStore<Dim> contacts_;
  NeighborSearch<Dim> neighbors_;
  Kokkos::View<double***> wall_shear_, wall_block_sums_;
  WallPartials wall_partials_;
  std::shared_ptr<MembraneHook<Dim>> membrane_;  // null unless attach_membrane
  std::shared_ptr<HaloHook<Dim>> halo_;          // null in one process
  // After adopt_particles: the old contact of each row of the renumbered old list, which the
  // rebuild's previous_index points into.
  std::vector<int> contact_origin_;
  std::vector<Crack> pending_cracks_;  // taken off the device before a renumbering, not yet drained
  StepTallies tallies_;
  // The step report (see StepReport) and where the checks' reductions land before it.
  Kokkos::View<StepReport<Dim>> report_{"step_report"};
  mutable StepReport<Dim> report_host_{};
  struct CheckSums {
    Kokkos::View<double> excursion{"excursion"}, gravity_power{"gravity_power"}, kinetic{"check_kinetic"},
        elastic{"check_elastic"};
    Kokkos::View<long> fault{"check_fault"};
    Kokkos::View<Kokkos::MaxLoc<double, int>::value_type> fastest{"check_fastest"};
  } sums_;
  // A fault check launched and not read yet, and what it covers.
  mutable bool check_pending_ = false, check_kinetic_ = false, check_balance_ = false;
  // Where a fault it finds arose: within a step (a rebuild's check) or in the steps after the
  // last check that found none, up to checked_step_.
  bool in_step_ = false;
  mutable bool checked_in_step_ = false;
  mutable long checked_step_ = 0, clean_step_ = 0;
  double step_dt_ = 0;  // the dt of the step begun (a rebuild may change dt_ within it)
  // Host copies of tallies_ (valid while the flags say so); energy_ also holds the host-only
  // fields initial and gravity_work.
  mutable std::vector<WallLoad<Dim>> wall_loads_;
  mutable WallLoad<Dim> membrane_load_;
  mutable bool loads_on_host_ = true, energy_on_host_ = true;
  FlatJointStore<Dim> joints_;
  CrackBuffer<Dim> cracks_;
  std::optional<AcousticEmission<Dim>> ae_;  // only when config_.acoustic_emission
  bool cracks_since_ae_ = false;              // elements broke since the last AE update
  mutable bool joint_energies_current_ = true;  // contacts_.elastic_energy holds the joints' energies
  mutable EnergyBalance energy_;
  double dt_ = 0, critical_dt_ = 0, time_ = 0;
  long step_ = 0;
};


extern template class Simulation<2>;
extern template class Simulation<3>;

}  // namespace fjdem
