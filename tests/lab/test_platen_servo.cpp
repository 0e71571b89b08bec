// The adaptive platen speed (lab/platen_servo.hpp) and the quasi-static check of a loading stage.
#include <catch2/catch.hpp>

#include <cmath>

#include "lab/laboratory_test.hpp"
#include "lab/platen_servo.hpp"

using namespace fjdem;

namespace {

LoadingParams adaptive_loading() {
  LoadingParams ld;
  ld.platen_control = "adaptive";
  ld.platen_speed = 0.05;
  ld.min_platen_speed = 0.005;
  ld.target_crack_rate = 3e-4;
  return ld;
}

}  // namespace

TEST_CASE("the crack rate is the share of the bonds broken per crossing time of the specimen", "[servo]") {
  // 10 of 1000 bonds over a sample two crossing times long: 0.5 % per crossing.
  CHECK(crack_rate(10, 1000, 2e-4, 1e-4) == Approx(0.005));
  CHECK(crack_rate(10, 0, 2e-4, 1e-4) == 0.0);  // no bonds: nothing to steer by
  CHECK(crack_rate(0, 1000, 2e-4, 1e-4) == 0.0);
}

TEST_CASE("constant platen control keeps the platen speed whatever the cracking", "[servo]") {
  LoadingParams ld = adaptive_loading();
  ld.platen_control = "constant";
  for (double rate : {0.0, 3e-4, 0.1}) CHECK(adapted_platen_speed(ld, 0.02, rate) == ld.platen_speed);
  CHECK(slowest_platen_speed(ld) == ld.platen_speed);
}

TEST_CASE("before the first crack the adaptive servo runs up to its fastest speed", "[servo]") {
  const LoadingParams ld = adaptive_loading();
  CHECK(adapted_platen_speed(ld, ld.platen_speed, 0.0) == ld.platen_speed);
  CHECK(adapted_platen_speed(ld, ld.min_platen_speed, 0.0) == 2 * ld.min_platen_speed);
  CHECK(slowest_platen_speed(ld) == ld.min_platen_speed);
}

TEST_CASE("the adaptive servo holds a specimen whose cracking follows the loading rate at the target rate",
          "[servo]") {
  const LoadingParams ld = adaptive_loading();
  // Quasi-static cracking: cracks per unit strain are a property of the specimen, so the crack
  // rate per crossing time grows in proportion to the platen speed, rate = c v; the servo's
  // fixed point is v* = target / c, here inside the speed range.
  const double c = 0.015;  // 1 / (m/s)
  const double fixed_point = ld.target_crack_rate / c;
  REQUIRE(fixed_point > ld.min_platen_speed);
  REQUIRE(fixed_point < ld.platen_speed);
  for (double start : {ld.platen_speed, ld.min_platen_speed}) {
    double v = start;
    for (int sample = 0; sample < 10; ++sample) v = adapted_platen_speed(ld, v, c * v);
    // Once the factor target / rate is inside its clamp, one sample lands on v*.
    CHECK(v == Approx(fixed_point).epsilon(1e-12));
  }
}

TEST_CASE("a burst of cracks quarters the platen speed per sample, and calm doubles it, within the range",
          "[servo]") {
  const LoadingParams ld = adaptive_loading();
  double v = ld.platen_speed;
  v = adapted_platen_speed(ld, v, 0.1);  // a cascade: far above the target
  CHECK(v == Approx(ld.platen_speed / 4));
  for (int sample = 0; sample < 5; ++sample) v = adapted_platen_speed(ld, v, 0.1);
  CHECK(v == ld.min_platen_speed);
  for (int sample = 0; sample < 5; ++sample) v = adapted_platen_speed(ld, v, 0.0);  // settled
  CHECK(v == ld.platen_speed);
}

TEST_CASE("the quasi-static check counts rising samples up to the peak, not seating, unloading or failure",
          "[servo]") {
  LoadingProgress loading;
  // deviator [MPa] and ratio per sample: seating (below 10 % of the peak), a rise, a dip, the
  // peak, and failure after it.
  const double deviator[] = {0.1, 0.5, 2.0, 4.0, 3.9, 6.0, 10.0, 5.0, 2.0};
  const double ratio[] = {0.5, 0.2, 0.02, 0.003, 0.05, 0.015, 0.012, 0.3, 0.4};
  for (int k = 0; k < 9; ++k) {
    CurvePoint p;
    p.axial_strain = 1e-3 * k;
    p.deviator = 1e6 * deviator[k];
    loading.curve.push_back(p);
    loading.curve_unbalanced.push_back(ratio[k]);
  }
  RunSummary summary;
  count_quasi_static_warnings(loading, 0.01, summary);
  // Counted: 2.0 (0.02), 6.0 (0.015), 10.0 (0.012). Not: seating 0.1 and 0.5 (< 1 MPa), the
  // dip 3.9, the post-peak 5.0 and 2.0.
  CHECK(summary.quasi_static_warnings == 3);
  CHECK(summary.max_unbalanced_ratio == 0.02);
}
