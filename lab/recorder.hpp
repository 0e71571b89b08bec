// What a laboratory test writes while it runs (docs/output.md): the time-series rows, the crack
// catalogue, particle and joint frames, the fabric and acoustic-emission rows, the curve analysis
// and its damage stages at the end of loading, and checkpoints (docs/checkpoint.md). The test
// (lab/laboratory_test.hpp) holds one and calls it at a few points of its stages; the tables are
// those of lab/tables.hpp.
#pragma once
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Kokkos_Core.hpp>

#include "analysis/ae_catalogue.hpp"
#include "analysis/curve.hpp"
#include "analysis/fabric.hpp"
#include "core/particles.hpp"
#include "core/simulation.hpp"
#include "core/state_archive.hpp"
#include "io/output.hpp"
#include "io/scene.hpp"
#include "io/xdmf.hpp"
#include "kernels/fabric.hpp"
#include "lab/specimen.hpp"
#include "lab/summary.hpp"

namespace fjdem {

// When the laboratory stages write checkpoints (scene [checkpoint]), and where.
struct CheckpointSchedule {
  using Clock = std::chrono::steady_clock;
  std::string path;                  // the checkpoint file
  std::string scene_path;            // for the restart command in messages
  int interval_steps = 0;
  double interval_seconds = 0;
  long last_step = -1;               // step of the last checkpoint written or restarted from
  std::string last_path;             // and its file
  Clock::time_point last_time = Clock::now();

  bool due(long step) const {
    if (step == last_step) return false;
    if (interval_steps > 0 && step % interval_steps == 0) return true;
    return interval_seconds > 0 && std::chrono::duration<double>(Clock::now() - last_time).count() >= interval_seconds;
  }
};

// A run over several processes checkpoints into one file per rank: rank 0 into the checkpoint's
// path, written last, which names the step; rank r > 0 into this path for that step, written
// first. A kill at any moment leaves rank 0's file naming a step whose rank files are complete.
std::string rank_checkpoint_path(const std::string& path, long step, int rank);

template <int Dim>
class Recorder {
 public:
  // The fabric and the acoustic-emission catalogue when the scene asks for them; the frames show
  // the simulation's particles. The summary's crack and bond counts are kept here. With a halo
  // (a rank of a model run by several processes) every rank calls the same methods at the same
  // points: the frames, joint rows and cracks are gathered to rank 0, which writes them.
  Recorder(const Scene& scene, Simulation<Dim>& sim, RunSummary& summary);

  // The files written to, from the start of the test's run on (null on ranks other than 0).
  void attach(OutputFile* out, XdmfRecorder* xdmf);
  OutputFile& out() { return *out_; }
  // After the joints are installed: what the frames measure damage against (kernels/damage.hpp).
  void remember_installed_bonds();
  bool loading_stage() const { return loading_stage_; }

  void write_frame();
  // The joints of this frame into /joint_frames; returns how many.
  std::uint64_t write_joint_rows();
  void drain_cracks();
  // One row of the time series, with the fabric and acoustic-emission rows due with it; returns
  // the unbalanced-force ratio of the row.
  double sample(const SpecimenMeasure& m, const EnergyBalance& e, double axial_strain, double lateral_strain,
              double volumetric_strain);
  // The start of the loading stage: fabric trace and AE strains count from here.
  void begin_loading();
  // The curve analysis and the damage stages into their tables.
  void write_curve_analysis(const std::vector<long>& steps, const std::vector<double>& times,
                            const std::vector<CurvePoint>& curve, long start_step, double start_time,
                            double confining_stress);
  // The summary's fabric, at the end of the loading stage.
  void summarise_fabric(double axial_strain, double strain_at_peak);
  // End of run: the last cracks and acoustic-emission events, and the last frame.
  void finish();

  void set_checkpoints(const CheckpointSchedule& schedule) { checkpoints_ = schedule; }
  bool checkpoint_due() const { return checkpoints_.due(sim_.step_count()); }
  // The run, the output's sizes, the simulation and (through save_laboratory) the laboratory's group.
  void write_checkpoint(const std::function<void(StateWriter&)>& save_laboratory);
  // After a restart from `path`: it counts as the last checkpoint.
  void resumed_from(const std::string& path);
  // The stop that SIGINT or SIGTERM asked for, `stage` naming where in the message.
  [[noreturn]] void stop(int signal_number, const std::string& stage);
  // After a fault: what is left to look at and to go on from.
  std::string files_after_fault() const;
  std::uint64_t last_checkpoint_bytes() const { return last_checkpoint_bytes_; }
  double last_checkpoint_seconds() const { return last_checkpoint_seconds_; }

  // Its part of the laboratory's checkpoint group: scalars (Self const or not), then the rest.
  template <class Self, class Visit>
  static void visit_scalars(Self& self, Visit&& visit) {
    visit("rows", self.rows_);
    visit("loading_stage", self.loading_stage_);
    visit("last_fabric_step", self.last_fabric_step_);
  }
  void save_state(StateWriter& w) const;
  void load_state(StateReader& r);

 private:
  // A per-particle field of a frame (its values row by row over the simulation's particles): as
  // it is in one process; with a halo every rank's owned rows, put together on rank 0.
  std::vector<double> whole_model(const std::vector<double>& field) const;
  // The installed bonded pairs' keys (kernels/damage.hpp) in the particles' present numbering.
  Kokkos::View<std::uint64_t*> bonded_joint_keys_now() const;
  // One row of the fabric table; during the loading stage also a point of the summary's trace.
  void write_fabric_row(double axial_strain);
  // Finished acoustic-emission events (with `all`, the open ones too) into the ae_events table.
  void record_acoustic_emission(bool all);
  // End of run: the last events, their damage stages (known once the curve is analysed), statistics.
  void finish_acoustic_emission();

  static constexpr int kLoadingAxis = Dim - 1;  // lab/specimen.hpp: y in 2D, z in 3D
  const Scene& scene_;
  Simulation<Dim>& sim_;
  RunSummary& summary_;
  OutputFile* out_ = nullptr;
  XdmfRecorder* xdmf_ = nullptr;
  // Bonded elements per particle at installation, and the pairs installed bonded; with a halo
  // those of the owned particles (in owned order) and the pairs in global ids.
  Kokkos::View<int*> installed_bonds_;
  Kokkos::View<std::uint64_t*> bonded_joint_keys_;
  long rows_ = 0;
  std::unique_ptr<ContactFabric<Dim>> fabric_;  // only when the scene asks for fabric
  bool loading_stage_ = false;
  long last_fabric_step_ = -1;
  std::vector<FabricPoint> fabric_trace_;  // loading stage
  std::optional<AeCatalogue> ae_;          // only when the scene asks for acoustic emission
  CheckpointSchedule checkpoints_;
  std::string last_rank_checkpoint_;  // with a halo on rank r > 0: its file of the last checkpoint
  std::uint64_t last_checkpoint_bytes_ = 0;
  double last_checkpoint_seconds_ = 0;
};

extern template class Recorder<2>;
extern template class Recorder<3>;

}  // namespace fjdem
