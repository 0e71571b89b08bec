// The acoustic-emission catalogue on the host (spec: acoustic-emission.md, What each event
// reports): each finished event from the device (kernels/acoustic_emission.hpp) gets its
// eigenvalues and eigenvectors, M0, Mw, R-value and source type, its axial strain and, once the
// curve is analysed, its damage stage. Rows of the `ae_events` table (docs/output.md), and that
// table read back for `fjdem ae`.
#pragma once
#include <array>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "analysis/curve.hpp"
#include "core/ae_record.hpp"

namespace fjdem {

enum SourceType : int { kUnknownSource = 0, kTensileSource = 1, kShearSource = 2, kCompressiveSource = 3 };
const char* source_type_name(int type);

// R-value bounds of the source types (spec: R > 30 tensile, R < -30 compressive, else shear).
struct AeClassification {
  double tensile_threshold = 30.0;
  double compressive_threshold = -30.0;
};

struct AeEvent {
  long id = 0;
  long first_step = 0, last_crack_step = 0, peak_step = 0;
  double first_time = 0, peak_time = 0;
  std::array<double, 3> position{0, 0, 0};     // m
  std::array<double, kAeTensorSize> tensor{};  // xx yy zz xy xz yz at the peak M0, N m
  std::array<double, 3> eigenvalues{0, 0, 0};  // m1 >= m2 >= m3, N m
  std::array<std::array<double, 3>, 3> eigenvectors{};  // eigenvectors[j]: unit vector of m_j
  double m0 = 0;        // N m (2D: N m per metre of thickness)
  double mw = 0;        // (2/3) log10(M0) - 6; -inf for M0 = 0
  double r_value = 0;   // Feignier and Young, in [-100, 100]; NaN for a zero tensor
  int source_type = kUnknownSource;
  int tension_cracks = 0, shear_cracks = 0, sources = 0;
  double axial_strain = 0;  // at the first crack, from the start of loading; NaN before loading
  int damage_stage = 0;     // 1..6 (docs/damage-stages.md); 0: before loading or not analysed
};

// Mw = (2/3) log10(M0) - 6.0 (M0 in N m).
double moment_magnitude(double m0);
// R = 100 tr(M) / (|tr(M)| + sum |m_i - tr(M)/3|).
double r_value(const std::array<double, 3>& eigenvalues);
int classify_source(double r_value, const AeClassification& c);
// Eigen-decomposition, M0, Mw, R and type of one finished event.
AeEvent analyse_event(const AeEventRecord& record, const AeClassification& c);
// The unit eigenvector of the eigenvalue of largest magnitude.
std::array<double, 3> principal_axis(const AeEvent& e);

// Axial strain of the loading stage at any step, interpolated between samples.
class StrainHistory {
 public:
  void add(long step, double axial_strain);
  // NaN before the first sample; the last value after the last one.
  double at(long step) const;
  bool empty() const { return steps_.empty(); }
  const std::vector<long>& steps() const { return steps_; }
  const std::vector<double>& strains() const { return strains_; }
  void assign(std::vector<long> steps, std::vector<double> strains) {
    steps_ = std::move(steps);
    strains_ = std::move(strains);
  }

 private:
  std::vector<long> steps_;
  std::vector<double> strains_;
};

// Stage of an axial strain among the six stages of the curve (1..6), 0 when there is none.
int damage_stage_of(double axial_strain, const CurveAnalysis& curve);

// The run's catalogue: analyses the events the device hands over, gives them their axial strain
// and, once the curve is analysed, their damage stage.
class AeCatalogue {
 public:
  explicit AeCatalogue(const AeClassification& c) : classification_(c) {}
  // Axial strain samples of the loading stage (the first at its start, strain 0).
  StrainHistory& strain() { return strain_; }
  // Analyses and keeps the events; returns their rows of the ae_events table.
  std::vector<std::vector<double>> add(const std::vector<AeEventRecord>& records);
  // The stage of every event so far; returns the damage_stage column.
  std::vector<double> assign_stages(const CurveAnalysis& curve);
  const std::vector<AeEvent>& events() const { return events_; }

  // Checkpoints (io/checkpoint.hpp): the events so far and the strain samples.
  template <class Writer>
  void save_checkpoint(Writer& w) const {
    w.records("events", events_);
    w.vector("strain_steps", strain_.steps());
    w.vector("strain_values", strain_.strains());
  }
  template <class Reader>
  void load_checkpoint(Reader& r) {
    events_ = r.template records<AeEvent>("events");
    strain_.assign(r.template vector<long>("strain_steps"), r.template vector<double>("strain_values"));
  }

 private:
  AeClassification classification_;
  StrainHistory strain_;
  std::vector<AeEvent> events_;
};

// S-wave speed of the specimen material for the s_wave event window, m/s:
// v_s = sqrt(G / rho_bulk), G = E* / (2 (1 + nu)), nu = (kappa - 1) / (3 kappa + 1) in 2D and
// (kappa - 1) / (4 kappa + 1) in 3D (kappa = kn / ks, the micro-macro estimate of random
// assemblies), rho_bulk = density (1 - porosity). An estimate: E of a bonded assembly is E*
// within tens of per cent (docs/calibration-2d.md).
double s_wave_speed(int dimension, double effective_modulus, double stiffness_ratio, double density, double porosity);

// The `ae_events` table: its columns in order, one event as a row, and rows back to events.
const std::vector<std::string>& ae_event_columns();
std::vector<double> ae_event_row(const AeEvent& e);
std::vector<AeEvent> ae_events_from_columns(const std::map<std::string, std::vector<double>>& columns);


}  // namespace fjdem
