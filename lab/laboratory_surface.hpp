// The membrane and the virtual DIC in a laboratory test (lab/laboratory_test.cpp calls these at a few
// points): the membrane replaces the lateral walls and carries sigma3, the platens servo on its
// cross-section during the isotropic stage, and the DIC evaluates from the start of axial
// loading. Tables and frames written: docs/output.md (membrane, dic, dic_stages, dic_frames,
// dic_cells); formulas and choices: docs/membrane.md.
#pragma once
#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "analysis/curve.hpp"
#include "io/output.hpp"
#include "io/scene.hpp"
#include "core/simulation.hpp"
#include "lab/specimen.hpp"
#include "coupling/dic.hpp"
#include "coupling/membrane_coupling.hpp"
#include "lab/membrane_summary.hpp"

namespace fjdem {

// The container's walls without the lateral ones when the membrane holds the lateral surface.
template <int Dim>
WallSet<Dim> lateral_walls_for(const Scene& scene, WallSet<Dim> walls);

// Declares the membrane and DIC tables and frame groups the scene asks for (before start()).
void define_surface_outputs(OutputFile& out, const Scene& scene);
const std::vector<std::string>& membrane_columns();
const std::vector<std::string>& dic_columns();
const std::vector<std::string>& dic_stage_columns();

template <int Dim>
class LaboratorySurface {
 public:
  // Wraps the specimen in the membrane (after the joints are installed) and sets up the DIC.
  LaboratorySurface(const Scene& scene, const SpecimenData& specimen, Simulation<Dim>& sim,
                    MembraneRunSummary& summary);

  bool holds_lateral() const { return membrane_ != nullptr; }
  // The specimen's measures with the membrane's area and pressure (unchanged without membrane).
  SpecimenMeasure measure(const Simulation<Dim>& sim, const SpecimenMeasure& from_walls) const;
  // The PFC servo of lab/specimen.cpp on the two platens, over the membrane's cross-section.
  void servo_platens(Simulation<Dim>& sim, double target, double gain, double max_speed) const;
  // With each time-series row: the membrane table.
  void sample(OutputFile& out, const Simulation<Dim>& sim, double axial_strain, const SpecimenMeasure& m,
              bool loading);
  // The DIC reference and its first evaluation, at the start of axial loading.
  void begin_loading(const Particles<Dim>& p, const Simulation<Dim>& sim, OutputFile& out);
  // After each loading step: a DIC evaluation when due.
  void after_loading_step(long stage_step, const Particles<Dim>& p, const Simulation<Dim>& sim, OutputFile& out);
  // After the curve analysis: the stages against S, into dic_stages and the summary.
  void finish(const CurveAnalysis& curve, OutputFile& out);

  // The DIC and the series and summary kept so far (io/checkpoint.hpp); the membrane itself is
  // the simulation's.
  void save_checkpoint(StateWriter& w) const;
  void load_checkpoint(StateReader& r);

 private:
  void evaluate_dic(const Particles<Dim>& p, const Simulation<Dim>& sim, OutputFile& out);
  // The scalars a checkpoint holds, named once for save and load (Self const or not).
  template <class Self, class Visit>
  static void visit_scalars(Self& self, Visit&& visit);

  const Scene& scene_;
  MembraneRunSummary& summary_;
  MembraneCoupling<Dim>* membrane_ = nullptr;  // owned by the simulation
  std::optional<VirtualDic<Dim>> dic_;
  std::vector<DicSample> series_;
  std::vector<int> frame_of_;  // per evaluation: its frame in dic_frames, or -1
  double height0_ = 0, last_pressure_ = 0, pressure_sum_ = 0;
  long pressure_samples_ = 0, frames_ = 0;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

extern template class LaboratorySurface<2>;
extern template class LaboratorySurface<3>;

}  // namespace fjdem
