// The curve analysis on stress-strain curves whose moduli are known in closed form
// (docs/damage-stages.md): E, the end of compaction and E0, detected or at a given strain.
#include <catch2/catch.hpp>

#include <cmath>

#include "analysis/curve.hpp"

using namespace fjdem;

namespace {

// Samples of sigma(eps) every d_eps up to the peak at eps_peak, then a linear drop to half.
template <class Sigma>
std::vector<CurvePoint> sampled(Sigma sigma, double eps_peak, double d_eps) {
  std::vector<CurvePoint> c;
  const int n = static_cast<int>(std::lround(eps_peak / d_eps));
  for (int i = 0; i <= n; ++i) {
    CurvePoint p;
    p.axial_strain = i * d_eps;
    p.deviator = sigma(p.axial_strain);
    c.push_back(p);
  }
  const double peak = c.back().deviator;
  for (int i = 1; i <= 20; ++i) {
    CurvePoint p;
    p.axial_strain = eps_peak + i * d_eps;
    p.deviator = peak * (1.0 - 0.025 * i);
    c.push_back(p);
  }
  return c;
}

}  // namespace

TEST_CASE("a bilinear curve gives E0 as its first slope and E as its second, detected or at a given strain",
          "[analysis]") {
  const double k1 = 300e6, k2 = 900e6, eps1 = 2.5e-3, eps_peak = 1e-2;
  auto sigma = [&](double e) { return e < eps1 ? k1 * e : k1 * eps1 + k2 * (e - eps1); };
  const auto curve = sampled(sigma, eps_peak, 1e-5);

  const CurveAnalysis detected = analyse_curve(curve);
  REQUIRE(detected.valid);
  CHECK(detected.modulus == Approx(k2).epsilon(1e-9));
  // The window of the local tangent straddles the kink, so the detected end lies within a
  // window (peak / 25 samples) of it and E0 picks up a little of the second slope.
  CHECK(std::abs(detected.compaction_strain - eps1) < 4e-4);
  CHECK(detected.initial_modulus == Approx(k1).epsilon(0.05));

  const CurveAnalysis given = analyse_curve(curve, eps1);
  CHECK(given.compaction_strain == Approx(eps1).epsilon(1e-6));
  CHECK(given.initial_modulus == Approx(k1).epsilon(1e-6));
  CHECK(given.modulus == Approx(k2).epsilon(1e-9));
  CHECK(given.stages.front().strain_to == Approx(eps1).epsilon(1e-6));
}

TEST_CASE("on a tangent rising linearly from zero, E0 over a given strain X is E X / (2 eps_c)", "[analysis]") {
  // sigma = E eps^2 / (2 eps_c) up to eps_c, then linear with slope E. The least-squares line of
  // x^2 over [0, X] has slope X, so E0 over [0, X] is E X / (2 eps_c).
  const double E = 1e9, eps_c = 3e-3, eps_peak = 1.2e-2;
  auto sigma = [&](double e) { return e < eps_c ? E * e * e / (2 * eps_c) : E * (e - eps_c / 2); };
  const auto curve = sampled(sigma, eps_peak, 1e-5);
  for (double X : {1e-3, 2e-3, 3e-3}) {
    const CurveAnalysis a = analyse_curve(curve, X);
    CHECK(a.initial_modulus == Approx(E * X / (2 * eps_c)).epsilon(0.01));
  }
  // A given strain past the peak ends compaction at the peak.
  CHECK(analyse_curve(curve, 0.5).compaction_strain == Approx(eps_peak));
}
