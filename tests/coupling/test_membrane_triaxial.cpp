// Small triaxial tests in the membrane, end to end (lab/laboratory_test.cpp with loading.lateral =
// "membrane"), and the virtual DIC on them.
#include <catch2/catch.hpp>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "lab/laboratory.hpp"
#include "tests/support.hpp"

using namespace fjdem;
using fjdem::testing::read_column;
namespace fs = std::filesystem;

namespace {

Scene membrane_triaxial(int dimension) {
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
  s.loading.lateral = "membrane";
  s.membrane.enabled = true;
  s.dic.enabled = true;
  s.output.sample_interval = 100;
  s.output.file = (fs::temp_directory_path() / ("fjdem_membrane_" + std::to_string(dimension) + "d_" +
                                                std::to_string(getpid()) + ".h5")).string();
  return s;
}

template <int Dim>
void membrane_holds_confinement() {
  const Scene scene = membrane_triaxial(Dim);
  RunOptions options;
  options.quiet = true;
  const RunSummary summary = run_scene(scene, options);
  REQUIRE(summary.final_axial_strain >= scene.loading.max_axial_strain);
  if (std::getenv("FJDEM_TEST_SUMMARY")) std::printf("%s", format_summary(summary).c_str());
  const auto& m = summary.membrane_dic;
  REQUIRE(m.membrane);
  const double sigma3 = scene.loading.confining_stress;
  // The isotropic stage ends at equilibrium (unbalanced ratio < 1 %): the membrane's contact
  // pressure on the particles is sigma3 within 2 % (the tolerance the spec asks for; the stage's
  // own tolerance is 1 %, the membrane's hoop tension takes a few Pa).
  CHECK(m.confined_pressure == Approx(sigma3).epsilon(0.02));
  // While the platens load, the pressure follows the bulging specimen with the membrane's lag.
  CHECK(m.loading_pressure_mean == Approx(sigma3).epsilon(0.02));
  const auto deviator = read_column(scene.output.file, "/time_series/deviator_stress");
  CHECK(*std::max_element(deviator.begin(), deviator.end()) > 0.2 * sigma3);
  CHECK(summary.energy_error < 1e-2);
  // One copy each way per coupling step (plus the one download at the attach).
  CHECK(m.counters.uploads == m.counters.coupling_steps + 1);
  CHECK(m.counters.downloads == m.counters.coupling_steps + 1);
  // The DIC: one row at the start of loading, then one per sample; S starts at 0.
  const auto S = read_column(scene.output.file, "/dic/deviation");
  REQUIRE(S.size() >= 10);
  CHECK(S.front() < 1e-12);  // the reference itself: round-off of identical positions
  CHECK(S.back() > 0.0);
  fs::remove(scene.output.file);
}

}  // namespace

TEST_CASE("a 2D triaxial specimen between membrane bar chains holds sigma3 within 2 %", "[membrane][laboratory][2d]") {
  membrane_holds_confinement<2>();
}

TEST_CASE("a 3D triaxial cylinder wrapped in the membrane holds sigma3 within 2 %", "[membrane][laboratory][3d]") {
  membrane_holds_confinement<3>();
}
