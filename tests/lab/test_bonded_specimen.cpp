// Small bonded specimens loaded to failure: the shape of the curve, the crack types, and the
// growth of strength with confinement (spec: specimen-and-loading.md; reference-data.md).
#include <catch2/catch.hpp>

#include <cmath>

#include "lab/laboratory.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

// The small cross-backend scene (scenes/tests/small_bonded_2d.toml): ~300 disks, 80 % bonded,
// gapped unbonded joints.
Scene small_bonded() {
  return load_scene(std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml");
}

}  // namespace

TEST_CASE("a bonded 2D specimen compacts, stiffens, peaks and softens, cracking mostly in tension",
          "[laboratory][flat-joint][2d]") {
  Scene scene = small_bonded();
  scene.output.file = testing::scratch("ucs.h5").string();
  RunOptions quiet;
  quiet.quiet = true;
  const RunSummary s = run_scene(scene, quiet);
  const CurveAnalysis& c = s.curve;
  REQUIRE(c.valid);
  // Gapped elements close first: the initial modulus is below the linear one.
  CHECK(c.initial_modulus < c.modulus);
  CHECK(c.compaction_strain > 0.0);
  // A clear peak and a drop after it (the run stops at 70 % of the peak).
  CHECK(c.post_peak_drop);
  CHECK(s.stop_reason.find("post-peak") != std::string::npos);
  // Unconfined: tension cracks outnumber shear cracks (as in the laboratory reference).
  CHECK(s.tension_cracks > s.shear_cracks);
  // The first cracks appear before the end of the linear stage.
  REQUIRE(c.stages.size() == 6);
  CHECK(s.first_crack_strain > 0.0);
  CHECK(s.first_crack_strain < c.stages[3].strain_to);
  // The stages tile the curve in order.
  for (size_t k = 1; k < c.stages.size(); ++k) CHECK(c.stages[k].strain_from == c.stages[k - 1].strain_to);
}

TEST_CASE("triaxial peak strength grows with confinement and fits a Mohr-Coulomb envelope",
          "[laboratory][flat-joint][2d]") {
  const Scene base = small_bonded();
  // run_series re-parses the scene text with the overrides, as the command line does.
  Scene parsed = parse_scene(base.source_text, base.source_name, {"loading.mode=\"triaxial\"", "loading.confining_stress=1e6"});
  parsed.output.file = testing::scratch("series.h5").string();
  RunOptions quiet;
  quiet.quiet = true;
  quiet.output = parsed.output.file;
  const auto runs = run_series(parsed, "loading.confining_stress", {"1e6", "3e6", "5e6"}, quiet);
  REQUIRE(runs.size() == 3);
  CHECK(runs[0].peak_stress < runs[1].peak_stress);
  CHECK(runs[1].peak_stress < runs[2].peak_stress);
  std::vector<double> s3, s1;
  for (const auto& r : runs) {
    s3.push_back(r.confining_stress);
    s1.push_back(r.peak_stress);
  }
  const auto fit = fit_mohr_coulomb(s3, s1);
  REQUIRE(fit.valid);
  CHECK(fit.cohesion > 0.0);
  CHECK(fit.friction_angle > 5.0);
  CHECK(fit.friction_angle < 70.0);
}

TEST_CASE("a bonded 3D cylinder (Table 3 strengths) reaches a peak, softens and cracks", "[laboratory][flat-joint][3d]") {
  const Scene base = small_bonded();
  Scene scene = parse_scene(base.source_text, base.source_name,
                            {"dimension=3", "specimen.shape=\"cylinder\"", "specimen.mean_radius=0.8e-3",
                             "specimen.porosity=0.43", "flat_joint.tensile_strength=26e6", "flat_joint.cohesion=40e6",
                             "loading.max_axial_strain=0.08"});
  scene.output.file = testing::scratch("ucs3d.h5").string();
  RunOptions quiet;
  quiet.quiet = true;
  const RunSummary s = run_scene(scene, quiet);
  REQUIRE(s.joints > 0);
  REQUIRE(s.curve.valid);
  CHECK(s.curve.post_peak_drop);
  CHECK(s.curve.initial_modulus < s.curve.modulus);
  CHECK(s.tension_cracks + s.shear_cracks > 0);
  CHECK(s.bonds_intact < s.bonds_installed);
}

TEST_CASE("a Mohr-Coulomb fit recovers cohesion and friction angle from exact peaks", "[analysis]") {
  // sigma1 = sigma3 (1 + sin phi)/(1 - sin phi) + 2 c cos phi / (1 - sin phi), c = 2 MPa, phi = 30 deg.
  const double c = 2e6, phi = 30.0 * M_PI / 180.0;
  const double m = (1 + std::sin(phi)) / (1 - std::sin(phi)), q = 2 * c * std::cos(phi) / (1 - std::sin(phi));
  const std::vector<double> s3 = {1e6, 3e6, 5e6};
  std::vector<double> s1;
  for (double s : s3) s1.push_back(m * s + q);
  const auto fit = fit_mohr_coulomb(s3, s1);
  REQUIRE(fit.valid);
  CHECK(fit.cohesion == Approx(c).epsilon(1e-12));
  CHECK(fit.friction_angle == Approx(30.0).epsilon(1e-12));
  CHECK(fit.r_squared == Approx(1.0).epsilon(1e-12));
}

TEST_CASE("bonds drawn per joint bond phi_B of the joints; drawn per element, phi_B of every joint's elements",
          "[flat-joint][2d]") {
  auto installed = [](const std::string& bonding) {
    Scene scene = load_scene(std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml",
                             {"flat_joint.bonded_fraction=0.3", "flat_joint.bonding=\"" + bonding + "\"",
                              "loading.max_axial_strain=1e-5"});
    scene.output.file = fjdem::testing::scratch("bonding_" + bonding + ".h5").string();
    RunOptions options;
    options.quiet = true;
    return run_scene(scene, options);
  };
  const RunSummary joint = installed("joint"), element = installed("element");
  // Per joint: all of a joint's 8 elements or none.
  REQUIRE(joint.bonded_joints > 50);
  CHECK(joint.bonds_installed == 8L * joint.bonded_joints);
  // Per element: a joint keeps some bond unless all 8 draws miss (0.7^8 = 5.8 %), and a joint with
  // a bond holds 8 phi_B / (1 - 0.7^8) = 2.55 of them on average (binomial, 1.3 per joint).
  const double per_joint = static_cast<double>(element.bonds_installed) / element.bonded_joints;
  CHECK(per_joint == Approx(8 * 0.3 / (1 - std::pow(0.7, 8))).margin(4 * 1.3 / std::sqrt(element.bonded_joints)));
  CHECK(element.bonded_joints > 2.5 * joint.bonded_joints);
}
