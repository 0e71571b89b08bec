// End-to-end laboratory runs on small unbonded specimens.
#include <catch2/catch.hpp>
#include <unistd.h>

#include <algorithm>

#include <filesystem>
#include <numeric>
#include <string>
#include <vector>

#include "lab/laboratory.hpp"
#include "tests/support.hpp"

using namespace fjdem;
using fjdem::testing::read_column;
namespace fs = std::filesystem;

namespace {

Scene small_triaxial(int dimension) {
  Scene s;
  s.dimension = dimension;
  s.seed = 9;
  s.specimen.width = 0.010;
  s.specimen.height = 0.020;
  if (dimension == 2) {
    s.specimen.mean_radius = 0.42e-3;
    s.specimen.porosity = 0.19;
  } else {
    s.specimen.shape = "cylinder";
    s.specimen.mean_radius = 0.8e-3;
    s.specimen.porosity = 0.43;
  }
  s.material.friction = 0.5;
  s.damping.local = 0.7;
  s.loading.mode = "triaxial";
  s.loading.confining_stress = 1e6;
  s.loading.platen_speed = 0.02;
  s.loading.max_axial_strain = 0.01;
  s.output.sample_interval = 100;
  s.output.frame_interval = 2000;
  s.output.file = (fs::temp_directory_path() / ("fjdem_lab_" + std::to_string(dimension) + "d_" +
                                                std::to_string(getpid()) + ".h5")).string();
  return s;
}

template <int Dim>
void triaxial_holds_confinement() {
  const Scene scene = small_triaxial(Dim);
  RunOptions options;
  options.quiet = true;
  const RunSummary summary = run_scene(scene, options);
  REQUIRE(summary.final_axial_strain >= scene.loading.max_axial_strain);
  const auto strain = read_column(scene.output.file, "/time_series/axial_strain");
  const auto lateral = read_column(scene.output.file, "/time_series/lateral_stress");
  const auto deviator = read_column(scene.output.file, "/time_series/deviator_stress");
  REQUIRE(strain.size() > 20);
  // The loading stage: rows after the axial strain starts growing.
  double lateral_sum = 0;
  int rows = 0;
  for (size_t k = 0; k < strain.size(); ++k)
    if (strain[k] > 0.002) {
      lateral_sum += lateral[k];
      ++rows;
    }
  REQUIRE(rows > 5);
  // The servo holds sigma3 on average to the confinement tolerance (1 %) plus the lag of a
  // wall that follows a changing load (a few %).
  CHECK(lateral_sum / rows == Approx(scene.loading.confining_stress).epsilon(0.05));
  // A frictional granular specimen carries a deviator under confinement.
  CHECK(*std::max_element(deviator.begin(), deviator.end()) > 0.2 * scene.loading.confining_stress);
  CHECK(summary.energy_error < 1e-2);
  // Particle frames: the first, one every frame_interval steps, and the last.
  CHECK(read_column(scene.output.file, "/frames/time").size() == 2 + static_cast<size_t>(summary.steps / 2000));
  fs::remove(scene.output.file);
}

}  // namespace

TEST_CASE("a 2D triaxial test holds the confining stress while the platens load", "[laboratory][2d]") {
  triaxial_holds_confinement<2>();
}

TEST_CASE("a 3D triaxial test in a servo cylinder holds the confining stress while the platens load", "[laboratory][3d]") {
  triaxial_holds_confinement<3>();
}
