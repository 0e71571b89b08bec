#include "analysis/curve.hpp"

#include <algorithm>
#include <cmath>

namespace fjdem {

namespace {

// Least-squares slope of y over x for the points i in [from, to).
double slope(const std::vector<CurvePoint>& c, size_t from, size_t to, double CurvePoint::*y,
             double CurvePoint::*x = &CurvePoint::axial_strain) {
  if (to <= from + 1) return 0.0;
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  const double n = static_cast<double>(to - from);
  for (size_t i = from; i < to; ++i) {
    sx += c[i].*x;
    sy += c[i].*y;
    sxx += c[i].*x * (c[i].*x);
    sxy += c[i].*x * (c[i].*y);
  }
  const double d = n * sxx - sx * sx;
  return d > 0 ? (n * sxy - sx * sy) / d : 0.0;
}

// First pre-peak index whose deviator reaches `fraction` of the peak.
size_t first_reaching(const std::vector<CurvePoint>& c, size_t peak, double fraction) {
  for (size_t i = 0; i <= peak; ++i)
    if (c[i].deviator >= fraction * c[peak].deviator) return i;
  return peak;
}

}  // namespace

const std::vector<std::string>& damage_stage_names() {
  static const std::vector<std::string> names = {"compaction", "elastic (early)", "elastic (middle)",
                                                 "elastic (late)", "accelerated cracking", "post-peak failure"};
  return names;
}

CurveAnalysis analyse_curve(const std::vector<CurvePoint>& c, double given_compaction_strain) {
  CurveAnalysis a;
  if (c.size() < 10) return a;
  size_t peak = 0;
  for (size_t i = 1; i < c.size(); ++i)
    if (c[i].deviator > c[peak].deviator) peak = i;
  if (peak < 8 || c[peak].deviator <= 0) return a;
  a.valid = true;
  a.peak = c[peak].deviator;
  a.strain_at_peak = c[peak].axial_strain;
  a.post_peak_drop = c.back().deviator < 0.9 * a.peak;

  // E and Poisson ratio over the middle of the pre-peak curve.
  const size_t lo = first_reaching(c, peak, 0.4), hi = std::max(first_reaching(c, peak, 0.6) + 1, lo + 2);
  a.modulus = slope(c, lo, hi, &CurvePoint::deviator);
  a.poisson_ratio = -slope(c, lo, hi, &CurvePoint::lateral_strain);

  // End of compaction: the tangent modulus (local least squares over a window) first reaches
  // 90 % of E. Before it the curve is concave up. Where that happens moves with every bump of a
  // jagged curve, so a strain the laboratory gives takes its place.
  const size_t window = std::max<size_t>(2, peak / 25);
  size_t compaction_end = 0;
  if (given_compaction_strain > 0) {
    while (compaction_end < peak && c[compaction_end].axial_strain < given_compaction_strain) ++compaction_end;
  } else {
    for (size_t i = window; i + window <= hi; ++i) {
      if (slope(c, i - window, i + window, &CurvePoint::deviator) >= 0.9 * a.modulus) {
        compaction_end = i;
        break;
      }
    }
  }
  a.compaction_strain = c[compaction_end].axial_strain;
  a.initial_modulus = compaction_end >= 2 ? slope(c, 0, compaction_end + 1, &CurvePoint::deviator)
                                          : slope(c, 0, std::min<size_t>(3, peak), &CurvePoint::deviator);

  // Crack damage: the volumetric strain turns from compaction to dilation (its maximum before
  // the peak) when it is measured; otherwise the tangent modulus falls below half of E.
  size_t damage = peak;
  double vmax = -1e300;
  bool measured = false;
  for (size_t i = 0; i <= peak; ++i) {
    measured |= c[i].volumetric_strain != 0.0;
    if (c[i].volumetric_strain > vmax) {
      vmax = c[i].volumetric_strain;
      damage = i;
    }
  }
  a.damage_from_volumetric = measured && damage > compaction_end && damage < peak;
  if (!a.damage_from_volumetric) {
    damage = peak;
    for (size_t i = std::max(hi, window); i + window <= peak; ++i)
      if (slope(c, i - window, i + window, &CurvePoint::deviator) < 0.5 * a.modulus) {
        damage = i;
        break;
      }
  }
  damage = std::max(damage, compaction_end + 3);
  damage = std::min(damage, peak);
  a.crack_damage_stress = c[damage].deviator;

  const double cracks_at_peak = c[peak].cracks;
  a.crack_initiation_stress = a.peak;
  for (size_t i = 0; i <= peak; ++i)
    if (cracks_at_peak > 0 && c[i].cracks >= 0.05 * cracks_at_peak) {
      a.crack_initiation_stress = c[i].deviator;
      break;
    }

  // Six stages: compaction, three thirds of the elastic range, accelerated cracking, post-peak.
  const size_t elastic_span = damage - compaction_end;
  const size_t bounds[7] = {0, compaction_end, compaction_end + elastic_span / 3,
                            compaction_end + 2 * elastic_span / 3, damage, peak, c.size() - 1};
  const auto& names = damage_stage_names();
  for (int s = 0; s < 6; ++s) {
    DamageStage st;
    st.name = names[s];
    const auto& from = c[bounds[s]];
    const auto& to = c[bounds[s + 1]];
    st.strain_from = from.axial_strain;
    st.strain_to = to.axial_strain;
    st.stress_from = from.deviator;
    st.stress_to = to.deviator;
    st.cracks = to.cracks - from.cracks;
    a.stages.push_back(st);
  }
  return a;
}

MohrCoulombFit fit_mohr_coulomb(const std::vector<double>& s3, const std::vector<double>& s1) {
  MohrCoulombFit f;
  const size_t n = s3.size();
  if (n < 2 || s1.size() != n) return f;
  double sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
  for (size_t i = 0; i < n; ++i) {
    sx += s3[i];
    sy += s1[i];
    sxx += s3[i] * s3[i];
    sxy += s3[i] * s1[i];
    syy += s1[i] * s1[i];
  }
  const double d = n * sxx - sx * sx;
  if (d <= 0) return f;
  f.slope = (n * sxy - sx * sy) / d;
  f.intercept = (sy - f.slope * sx) / n;
  const double ss_tot = syy - sy * sy / n;
  double ss_res = 0;
  for (size_t i = 0; i < n; ++i) ss_res += std::pow(s1[i] - f.slope * s3[i] - f.intercept, 2);
  f.r_squared = ss_tot > 0 ? 1 - ss_res / ss_tot : 1.0;
  if (f.slope <= 1.0) return f;  // no friction: not a Mohr-Coulomb material
  const double sin_phi = (f.slope - 1) / (f.slope + 1);
  const double phi = std::asin(sin_phi);
  f.friction_angle = phi * 180.0 / M_PI;
  f.cohesion = f.intercept * (1 - sin_phi) / (2 * std::cos(phi));
  f.valid = true;
  return f;
}

}  // namespace fjdem
