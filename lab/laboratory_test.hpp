// The laboratory stages of a test (spec: specimen-and-loading.md, Loading): the specimen's
// particles in the container or between the Brazilian platens, flat joints installed, isotropic
// confinement to sigma3, then the platens at constant speed until the stop rule, the curve
// analysed at the end. What it writes on the way goes through its Recorder (lab/recorder.hpp).
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "analysis/curve.hpp"
#include "core/particles.hpp"
#include "core/simulation.hpp"
#include "core/state_archive.hpp"
#include "io/output.hpp"
#include "io/scene.hpp"
#include "io/xdmf.hpp"
#include "lab/laboratory_surface.hpp"
#include "lab/progress.hpp"
#include "lab/recorder.hpp"
#include "lab/specimen.hpp"
#include "lab/summary.hpp"

namespace fjdem {

// The time loop's configuration for the laboratory stages: contact and joint laws, damping, time
// step, fault checks, acoustic emission. Joints act up to the installation gap x smallest_radius.
SimulationConfig loading_config(const Scene& scene, double smallest_radius);
// loading_config with the bounds of the neighbour search about the specimen.
template <int Dim>
SimulationConfig laboratory_config(const Scene& scene, const SpecimenData& specimen);
// How the scene's flat joints are installed, up to installation_gap.
JointInstallation joint_installation(const Scene& scene, double installation_gap);

// The bookkeeping of the loading stage, kept across a checkpoint.
struct LoadingProgress {
  long max_steps = 0;      // of the progress line
  long cracks_before = 0;  // cracks when loading began
  long start_step = 0;
  double start_time = 0;
  double peak = 0, strain_at_peak = 0, sigma1_at_peak = 0;
  std::vector<CurvePoint> curve;
  std::vector<long> curve_steps;
  std::vector<double> curve_times;
  std::vector<double> curve_unbalanced;  // the unbalanced-force ratio at each sample

  void save_checkpoint(StateWriter& w) const;
  void load_checkpoint(StateReader& r);
};

// The quasi-static check of a loading stage: the rising samples up to the peak whose
// unbalanced-force ratio exceeds `limit` (summary.quasi_static_warnings, max_unbalanced_ratio).
// Samples below kSeatingFraction of the peak deviator are seating: the ratio divides by contact
// forces near zero there and is large at any platen speed (docs/accuracy.md, Loading law).
constexpr double kSeatingFraction = 0.1;
void count_quasi_static_warnings(const LoadingProgress& loading, double limit, RunSummary& summary);

template <int Dim>
class LaboratoryTest {
 public:
  // Builds the simulation (the time step is checked here) and installs the joints; nothing is
  // written yet, so a refused scene leaves no output file. With `halos` this process runs its
  // rank's part of the specimen (docs/scaling.md) and rank 0 writes the output; restart_ids: at
  // a restart, the rank's particles its checkpoint recorded.
  LaboratoryTest(const Scene& scene, const SpecimenData& specimen, Progress& progress, RunSummary& summary,
                 const HaloMaker* halos = nullptr, const std::vector<int>& restart_ids = {});
  LaboratoryTest(const LaboratoryTest&) = delete;  // its recorder refers to its simulation
  LaboratoryTest& operator=(const LaboratoryTest&) = delete;

  // The stages from where the test stands (the start, or a checkpoint's stage); `loading` false:
  // the first and last frame only (fjdem pack, loading.mode = "none"). With a halo only rank 0
  // has the files; the others pass null.
  void run(bool loading, OutputFile* out, XdmfRecorder* xdmf);

  // Where checkpoints go; the run checks them between steps.
  void set_checkpoints(const CheckpointSchedule& schedule) { recorder_.set_checkpoints(schedule); }

  // The state of the test into / from a checkpoint (docs/checkpoint.md); load_checkpoint follows
  // the construction from the same scene and specimen, and run() then goes on where it stopped.
  void write_checkpoint();
  void load_checkpoint(StateReader& r);

  std::uint64_t last_checkpoint_bytes() const { return recorder_.last_checkpoint_bytes(); }
  double last_checkpoint_seconds() const { return recorder_.last_checkpoint_seconds(); }
  const Simulation<Dim>& simulation() const { return sim_; }

 private:
  enum class Stage : int { kStart = 0, kConfining = 1, kLoading = 2 };

  // What the simulation is built on: the specimen's particles (with a halo the rank's part) and
  // the configuration.
  struct Start {
    Particles<Dim> particles;
    SimulationConfig config;
    std::shared_ptr<HaloHook<Dim>> halo;
  };
  static Start start_of(const Scene& scene, const SpecimenData& specimen, const HaloMaker* halos,
                        const std::vector<int>& restart_ids);
  LaboratoryTest(const Scene& scene, const SpecimenData& specimen, Progress& progress, RunSummary& summary,
                 const Start& start);

  // The scalars of the test and of its summary that a checkpoint holds, named once for
  // save_state and load_state (Self const or not; Store the writer or the reader).
  template <class Self, class Store, class Visit>
  static void visit_scalars(Self& self, Store& store, Visit&& visit);
  void save_state(StateWriter& w) const;
  void load_state(StateReader& r);

  // Between two steps of a stage: a checkpoint when one is due, and the stop that SIGINT or
  // SIGTERM asked for (after a checkpoint, with the output flushed).
  void between_steps();

  double sigma3() const { return scene_.loading.mode == "triaxial" ? scene_.loading.confining_stress : 0.0; }
  double max_wall_speed() const { return 10.0 * scene_.loading.platen_speed; }
  SpecimenMeasure measure() const;
  // Progress line and particle frames (output.frame_interval; 0: first and last only).
  void after_step(long stage_step);
  void reference();
  // One row of the time series; returns the measures and the unbalanced-force ratio it wrote.
  struct Sampled {
    SpecimenMeasure measure;
    double unbalanced_force_ratio;
  };
  Sampled sample();

  // Both platens toward the centre at `speed`.
  void set_platen_speed(double speed);
  // Height over the shear-wave speed: the time a crack's stress wave takes to cross the specimen.
  double crossing_time() const;
  // Isotropic confinement: every wall servo-controlled to sigma3.
  void confine();
  // The start of the loading stage: the platens set moving, the curve's bookkeeping begun.
  void begin_loading();
  // Platens at constant or adaptive speed (lab/platen_servo.hpp) while the lateral walls hold
  // sigma3, until the stop rule. A restart comes in here with the bookkeeping of begin_loading()
  // restored from its checkpoint (the platen speed is the walls' velocity, in the simulation's).
  void load();

  const Scene& scene_;
  Progress& progress_;
  RunSummary& summary_;
  Simulation<Dim> sim_;
  Recorder<Dim> recorder_;
  double height0_ = 0;
  double disc_diameter_ = 0, disc_thickness_ = 0;  // Brazilian test only (lab/brazilian.hpp)
  typename Particles<Dim>::Vectors x_reference_;  // positions at the start of the stage (a rank's owned ones)
  double axial_strain_ = 0, lateral_strain_ = 0, volumetric_strain_ = 0;
  std::optional<LaboratorySurface<Dim>> surface_;  // only when the scene asks for a membrane or DIC
  Stage stage_ = Stage::kStart;
  long stage_steps_ = 0;                   // steps of the current stage done
  LoadingProgress loading_;
};

extern template class LaboratoryTest<2>;
extern template class LaboratoryTest<3>;

}  // namespace fjdem
