// The damage stages of a test against the virtual DIC's strain spread S (spec:
// membrane-and-dic.md): S at each stage's ends and its growth rate over the stage.
#pragma once
#include <string>
#include <vector>

#include "analysis/curve.hpp"

namespace fjdem {

// One damage stage (analysis/curve.hpp) against the DIC strain-variance series.
struct DicStageCheck {
  std::string name;
  double strain_from = 0, strain_to = 0;
  double deviation_from = 0, deviation_to = 0;  // S at the stage's ends (linear interpolation)
  double growth_rate = 0;                       // (S_to - S_from) / (strain_to - strain_from)
  double log_growth_rate = 0;                   // ln(S_to / S_from) / (strain_to - strain_from)
  int sample_to = -1;                           // the DIC evaluation nearest the stage's end
};

// One row of the S series; the stages are cross-checked against the series.
struct DicSample {
  double axial_strain = 0;
  double deviation = 0;  // S
};
std::vector<DicStageCheck> check_stages_against_dic(const CurveAnalysis& curve, const std::vector<DicSample>& series);

}  // namespace fjdem
