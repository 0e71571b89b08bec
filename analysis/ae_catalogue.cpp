#include "analysis/ae_catalogue.hpp"


#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "core/errors.hpp"

namespace fjdem {

namespace {
const double kNaN = std::numeric_limits<double>::quiet_NaN();
}

const char* source_type_name(int type) {
  switch (type) {
    case kTensileSource: return "tensile";
    case kShearSource: return "shear";
    case kCompressiveSource: return "compressive";
    default: return "none";
  }
}

double moment_magnitude(double m0) {
  if (!(m0 > 0.0)) return -std::numeric_limits<double>::infinity();
  return 2.0 / 3.0 * std::log10(m0) - 6.0;
}

double r_value(const std::array<double, 3>& m) {
  const double trace = m[0] + m[1] + m[2];
  double deviatoric = 0.0;
  for (double mi : m) deviatoric += std::fabs(mi - trace / 3.0);
  const double denominator = std::fabs(trace) + deviatoric;
  return denominator > 0.0 ? 100.0 * trace / denominator : kNaN;
}

int classify_source(double r, const AeClassification& c) {
  if (std::isnan(r)) return kUnknownSource;
  if (r > c.tensile_threshold) return kTensileSource;
  if (r < c.compressive_threshold) return kCompressiveSource;
  return kShearSource;
}

AeEvent analyse_event(const AeEventRecord& rec, const AeClassification& c) {
  AeEvent e;
  e.id = rec.id;
  e.first_step = rec.first_step;
  e.last_crack_step = rec.last_crack_step;
  e.peak_step = rec.peak_step;
  e.first_time = rec.first_time;
  e.peak_time = rec.peak_time;
  for (int k = 0; k < 3; ++k) e.position[k] = rec.centre[k];
  for (int k = 0; k < kAeTensorSize; ++k) e.tensor[k] = rec.tensor[k];
  e.tension_cracks = rec.tension_cracks;
  e.shear_cracks = rec.shear_cracks;
  e.sources = rec.sources;

  Eigen::Matrix3d m;
  m << rec.tensor[kMxx], rec.tensor[kMxy], rec.tensor[kMxz],
       rec.tensor[kMxy], rec.tensor[kMyy], rec.tensor[kMyz],
       rec.tensor[kMxz], rec.tensor[kMyz], rec.tensor[kMzz];
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(m);
  // Eigen sorts ascending; the catalogue lists m1 >= m2 >= m3.
  for (int j = 0; j < 3; ++j) {
    e.eigenvalues[j] = solver.eigenvalues()(2 - j);
    Eigen::Vector3d v = solver.eigenvectors().col(2 - j);
    // A fixed sign: the largest component positive.
    int largest = 0;
    for (int k = 1; k < 3; ++k)
      if (std::fabs(v(k)) > std::fabs(v(largest))) largest = k;
    if (v(largest) < 0) v = -v;
    for (int k = 0; k < 3; ++k) e.eigenvectors[j][k] = v(k);
  }
  e.m0 = rec.m0;
  e.mw = moment_magnitude(e.m0);
  e.r_value = r_value(e.eigenvalues);
  e.source_type = classify_source(e.r_value, c);
  return e;
}

std::array<double, 3> principal_axis(const AeEvent& e) {
  int j = 0;
  for (int k = 1; k < 3; ++k)
    if (std::fabs(e.eigenvalues[k]) > std::fabs(e.eigenvalues[j])) j = k;
  return e.eigenvectors[j];
}

void StrainHistory::add(long step, double axial_strain) {
  steps_.push_back(step);
  strains_.push_back(axial_strain);
}

double StrainHistory::at(long step) const {
  if (steps_.empty() || step < steps_.front()) return kNaN;
  const auto it = std::upper_bound(steps_.begin(), steps_.end(), step);
  if (it == steps_.end()) return strains_.back();
  const size_t hi = static_cast<size_t>(it - steps_.begin()), lo = hi - 1;
  const double w = static_cast<double>(step - steps_[lo]) / static_cast<double>(steps_[hi] - steps_[lo]);
  return strains_[lo] + w * (strains_[hi] - strains_[lo]);
}

int damage_stage_of(double axial_strain, const CurveAnalysis& curve) {
  if (!curve.valid || curve.stages.empty() || std::isnan(axial_strain)) return 0;
  for (size_t s = 0; s < curve.stages.size(); ++s)
    if (axial_strain <= curve.stages[s].strain_to) return static_cast<int>(s) + 1;
  return static_cast<int>(curve.stages.size());
}

std::vector<std::vector<double>> AeCatalogue::add(const std::vector<AeEventRecord>& records) {
  std::vector<std::vector<double>> rows;
  for (const auto& record : records) {
    AeEvent e = analyse_event(record, classification_);
    e.axial_strain = strain_.at(e.first_step);
    events_.push_back(e);
    rows.push_back(ae_event_row(e));
  }
  return rows;
}

std::vector<double> AeCatalogue::assign_stages(const CurveAnalysis& curve) {
  std::vector<double> column;
  for (auto& e : events_) {
    e.damage_stage = damage_stage_of(e.axial_strain, curve);
    column.push_back(e.damage_stage);
  }
  return column;
}

double s_wave_speed(int dimension, double effective_modulus, double stiffness_ratio, double density, double porosity) {
  const double kappa = stiffness_ratio;
  const double nu = (kappa - 1.0) / ((dimension == 2 ? 3.0 : 4.0) * kappa + 1.0);
  const double shear_modulus = effective_modulus / (2.0 * (1.0 + nu));
  return std::sqrt(shear_modulus / (density * (1.0 - porosity)));
}

const std::vector<std::string>& ae_event_columns() {
  static const std::vector<std::string> columns = {
      "id", "first_step", "first_time", "peak_step", "peak_time", "last_crack_step", "x", "y", "z",
      "m_xx", "m_yy", "m_zz", "m_xy", "m_xz", "m_yz", "m1", "m2", "m3",
      "v1_x", "v1_y", "v1_z", "v2_x", "v2_y", "v2_z", "v3_x", "v3_y", "v3_z",
      "m0", "mw", "r_value", "source_type", "tension_cracks", "shear_cracks", "source_particles",
      "axial_strain", "damage_stage"};
  return columns;
}

std::vector<double> ae_event_row(const AeEvent& e) {
  std::vector<double> row = {static_cast<double>(e.id), static_cast<double>(e.first_step), e.first_time,
                             static_cast<double>(e.peak_step), e.peak_time, static_cast<double>(e.last_crack_step),
                             e.position[0], e.position[1], e.position[2]};
  row.insert(row.end(), e.tensor.begin(), e.tensor.end());
  row.insert(row.end(), e.eigenvalues.begin(), e.eigenvalues.end());
  for (const auto& v : e.eigenvectors) row.insert(row.end(), v.begin(), v.end());
  row.insert(row.end(), {e.m0, e.mw, e.r_value, static_cast<double>(e.source_type),
                         static_cast<double>(e.tension_cracks), static_cast<double>(e.shear_cracks),
                         static_cast<double>(e.sources), e.axial_strain, static_cast<double>(e.damage_stage)});
  return row;
}

std::vector<AeEvent> ae_events_from_columns(const std::map<std::string, std::vector<double>>& columns) {
  const auto& names = ae_event_columns();
  for (const auto& name : names)
    if (columns.count(name) == 0) throw InputError("the ae_events table has no column " + name);
  const size_t rows = columns.at("id").size();
  std::vector<AeEvent> events(rows);
  for (size_t r = 0; r < rows; ++r) {
    std::vector<double> row;
    for (const auto& name : names) row.push_back(columns.at(name)[r]);
    AeEvent& e = events[r];
    size_t k = 0;
    auto next = [&] { return row[k++]; };
    e.id = static_cast<long>(next());
    e.first_step = static_cast<long>(next());
    e.first_time = next();
    e.peak_step = static_cast<long>(next());
    e.peak_time = next();
    e.last_crack_step = static_cast<long>(next());
    for (double& x : e.position) x = next();
    for (double& m : e.tensor) m = next();
    for (double& m : e.eigenvalues) m = next();
    for (auto& v : e.eigenvectors)
      for (double& x : v) x = next();
    e.m0 = next();
    e.mw = next();
    e.r_value = next();
    e.source_type = static_cast<int>(next());
    e.tension_cracks = static_cast<int>(next());
    e.shear_cracks = static_cast<int>(next());
    e.sources = static_cast<int>(next());
    e.axial_strain = next();
    e.damage_stage = static_cast<int>(next());
  }
  return events;
}

}  // namespace fjdem
