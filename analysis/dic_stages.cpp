#include "analysis/dic_stages.hpp"

#include <cmath>

namespace fjdem {

namespace {

// S at axial strain e, linearly between the samples around it (the series grows in strain).
double deviation_at(const std::vector<DicSample>& series, double e) {
  if (e <= series.front().axial_strain) return series.front().deviation;
  for (std::size_t k = 1; k < series.size(); ++k)
    if (e <= series[k].axial_strain) {
      const auto& a = series[k - 1];
      const auto& b = series[k];
      const double span = b.axial_strain - a.axial_strain;
      return span > 0 ? a.deviation + (b.deviation - a.deviation) * (e - a.axial_strain) / span : b.deviation;
    }
  return series.back().deviation;
}

}  // namespace

std::vector<DicStageCheck> check_stages_against_dic(const CurveAnalysis& curve, const std::vector<DicSample>& series) {
  std::vector<DicStageCheck> out;
  if (!curve.valid || series.size() < 2) return out;
  for (const auto& stage : curve.stages) {
    DicStageCheck c;
    c.name = stage.name;
    c.strain_from = stage.strain_from;
    c.strain_to = stage.strain_to;
    c.deviation_from = deviation_at(series, stage.strain_from);
    c.deviation_to = deviation_at(series, stage.strain_to);
    const double span = c.strain_to - c.strain_from;
    if (span > 0) {
      c.growth_rate = (c.deviation_to - c.deviation_from) / span;
      if (c.deviation_from > 0 && c.deviation_to > 0) c.log_growth_rate = std::log(c.deviation_to / c.deviation_from) / span;
    }
    double best = 1e300;
    for (std::size_t k = 0; k < series.size(); ++k)
      if (std::fabs(series[k].axial_strain - c.strain_to) < best) {
        best = std::fabs(series[k].axial_strain - c.strain_to);
        c.sample_to = static_cast<int>(k);
      }
    out.push_back(c);
  }
  return out;
}

}  // namespace fjdem
