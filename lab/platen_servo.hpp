// The adaptive platen speed (loading.platen_control = "adaptive", docs/accuracy.md, Loading law):
// a servo on the crack rate, applied at each sample. The rate is the fraction of the installed
// bonded elements that broke per crossing time of the specimen (its height over the shear-wave
// speed): what a crack cascade needs to run its course and the stress to settle. The speed is
// scaled by target / rate, at most doubled and at least quartered per sample, between
// loading.min_platen_speed and loading.platen_speed. Before the first crack the platens run at
// loading.platen_speed (the elastic stages lose little accuracy at speed); where cracking
// accelerates they slow, as a press under feedback does, and after the peak the cascade keeps
// them slow. The unbalanced-force ratio cannot steer this: over a full specimen it averages a
// crack's local imbalance away (it stays below 0.004 through the peak of the 2D default scene).
#pragma once
#include <algorithm>

#include "io/scene.hpp"

namespace fjdem {

// The slowest the platens can move (an upper bound on the steps of a loading stage).
inline double slowest_platen_speed(const LoadingParams& loading) {
  return loading.platen_control == "adaptive" ? loading.min_platen_speed : loading.platen_speed;
}

// Bonded elements broken per installed one and per crossing time over one sample interval.
inline double crack_rate(double new_cracks, double bonds_installed, double sample_time, double crossing_time) {
  return bonds_installed > 0 && sample_time > 0 ? new_cracks / bonds_installed * crossing_time / sample_time : 0.0;
}

// The speed for the next samples, from the current one and the crack rate of the last sample.
inline double adapted_platen_speed(const LoadingParams& loading, double speed, double rate) {
  if (loading.platen_control != "adaptive") return loading.platen_speed;
  constexpr double kMostFaster = 2.0, kMostSlower = 0.25;  // per sample: no jump the specimen feels
  const double wanted = rate > 0.0 ? loading.target_crack_rate / rate : kMostFaster;
  const double factor = std::clamp(wanted, kMostSlower, kMostFaster);
  return std::clamp(speed * factor, loading.min_platen_speed, loading.platen_speed);
}

}  // namespace fjdem
