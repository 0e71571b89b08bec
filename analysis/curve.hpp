// What a laboratory curve says: peak, moduli, Poisson ratio and the six damage stages
// (docs/damage-stages.md), and the Mohr-Coulomb envelope of a series of triaxial peaks.
#pragma once
#include <string>
#include <vector>

namespace fjdem {

// One sample of the axial loading stage. Strains compression-positive, from the loading start.
struct CurvePoint {
  double axial_strain = 0;
  double lateral_strain = 0;     // < 0 when the specimen widens
  double volumetric_strain = 0;  // > 0 compaction, < 0 dilation
  double deviator = 0;           // Pa
  double cracks = 0;             // cumulative micro-cracks since the loading start
};

struct DamageStage {
  std::string name;
  double strain_from = 0, strain_to = 0;  // axial strain bounds
  double stress_from = 0, stress_to = 0;  // deviator bounds, Pa
  double cracks = 0;                      // micro-cracks in the stage
};

struct CurveAnalysis {
  bool valid = false;            // enough pre-peak samples to analyse
  double peak = 0;               // peak deviator, Pa
  double strain_at_peak = 0;
  double modulus = 0;            // E: tangent, least squares over 40-60 % of the peak
  double initial_modulus = 0;    // E0: least-squares slope over the compaction stage
  double poisson_ratio = 0;      // -d(lateral)/d(axial) over 40-60 % of the peak
  double compaction_strain = 0;  // end of the concave-up stage (detected or given)
  double crack_initiation_stress = 0;  // deviator when 5 % of the pre-peak cracks have formed
  double crack_damage_stress = 0;      // volumetric strain reversal (or modulus drop, see docs)
  bool damage_from_volumetric = false;
  bool post_peak_drop = false;   // the stress fell after the peak
  std::vector<DamageStage> stages;  // six, in order
};

// compaction_strain > 0 fixes the end of the compaction stage (the laboratory's epsilon_0, so
// that E0 spans the same strains as the laboratory's); 0 detects it on the curve.
CurveAnalysis analyse_curve(const std::vector<CurvePoint>& curve, double compaction_strain = 0.0);
// The names of the six stages, in order.
const std::vector<std::string>& damage_stage_names();

struct MohrCoulombFit {
  bool valid = false;
  double cohesion = 0;        // Pa
  double friction_angle = 0;  // degrees
  double slope = 0;           // d sigma1 / d sigma3
  double intercept = 0;       // sigma1 at sigma3 = 0, Pa
  double r_squared = 0;
};

// Least-squares line sigma1 = slope sigma3 + intercept through (sigma3, sigma1 at peak), then
// sin(phi) = (slope - 1) / (slope + 1), c = intercept (1 - sin phi) / (2 cos phi).
MohrCoulombFit fit_mohr_coulomb(const std::vector<double>& sigma3, const std::vector<double>& sigma1);

}  // namespace fjdem
