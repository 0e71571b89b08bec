// The fjdem command line, run as a user would: exit codes, one-line errors, untouched outputs.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "calibrate/calibration.hpp"
#include "io/run_tables.hpp"
#include "tests/support.hpp"

namespace fs = std::filesystem;

namespace {

using Result = fjdem::testing::CommandResult;

Result run(const std::string& args) { return fjdem::testing::run_command(std::string(FJDEM_BINARY) + " " + args); }

fs::path write_scene(const std::string& name, const std::string& text) {
  const fs::path dir = fs::temp_directory_path() / ("fjdem_cli_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p;
}

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

}  // namespace

TEST_CASE("fjdem --version and --help answer and exit 0", "[cli]") {
  const auto v = run("--version");
  CHECK(v.code == 0);
  CHECK(v.output.find("fjdem") != std::string::npos);
  const auto h = run("--help");
  CHECK(h.code == 0);
  CHECK(h.output.find("run") != std::string::npos);
  CHECK(h.output.find("pack") != std::string::npos);
  CHECK(h.output.find("check") != std::string::npos);
}

TEST_CASE("a bad scene value gets a one-line error naming key, line and value, exit 2, no output file", "[cli]") {
  const fs::path out = fs::temp_directory_path() / ("fjdem_cli_untouched_" + std::to_string(getpid()) + ".h5");
  fs::remove(out);
  const auto scene = write_scene("bad.toml", "dimension = 2\n[material]\ndensity = -5.0\n");
  const auto r = run("run " + scene.string() + " --output " + out.string());
  CHECK(r.code == 2);
  CHECK(lines(r.output) == 1);
  CHECK(r.output.find("material.density") != std::string::npos);
  CHECK(r.output.find(":3:") != std::string::npos);
  CHECK(r.output.find("-5") != std::string::npos);
  CHECK_FALSE(fs::exists(out));
}

TEST_CASE("unknown keys, bad --set values and missing files exit 2 with the offending name", "[cli]") {
  const auto scene = write_scene("typo.toml", "[specimen]\nwidht = 0.05\n");
  auto r = run("check " + scene.string());
  CHECK(r.code == 2);
  CHECK(r.output.find("specimen.widht") != std::string::npos);
  const auto good = write_scene("good.toml", "dimension = 2\n");
  r = run("check " + good.string() + " --set loading.mode=sideways");
  CHECK(r.code == 2);
  CHECK(r.output.find("loading.mode") != std::string::npos);
  CHECK(r.output.find("sideways") != std::string::npos);
  r = run("check /nonexistent/scene.toml");
  CHECK(r.code == 2);
  CHECK(r.output.find("/nonexistent/scene.toml") != std::string::npos);
  r = run("frobnicate");
  CHECK(r.code == 2);
}

TEST_CASE("a fixed time step above the critical one is refused unless forced", "[cli][time-step]") {
  const std::string base =
      "dimension = 2\n[specimen]\nwidth = 0.008\nheight = 0.016\nexpansion_steps = 200\nmax_relax_steps = 200\n";
  const auto scene = write_scene("dt.toml", base + "[time]\ndt = 1e-3\n");
  const fs::path out = fs::temp_directory_path() / ("fjdem_cli_dt_" + std::to_string(getpid()) + ".h5");
  auto r = run("run " + scene.string() + " --quiet --output " + out.string());
  CHECK(r.code == 2);
  CHECK(r.output.find("time.dt") != std::string::npos);
  CHECK(r.output.find("critical") != std::string::npos);
  CHECK_FALSE(fs::exists(out));

  // Forced, the run starts and the instability is detected and reported, not run silently.
  r = run("run " + scene.string() + " --quiet --output " + out.string() +
          " --set time.force_dt=true --set loading.mode=uniaxial");
  CHECK(r.code == 2);
  CHECK(r.output.find("unstable") != std::string::npos);
  fs::remove(out);
}

TEST_CASE("fjdem pack writes a specimen that a run reloads with specimen.load_from", "[cli][packing]") {
  const auto scene = write_scene("pack.toml",
                                 "dimension = 2\nseed = 4\n[specimen]\nwidth = 0.008\nheight = 0.016\n"
                                 "porosity = 0.19\n");
  const fs::path packed = fs::temp_directory_path() / ("fjdem_cli_pack_" + std::to_string(getpid()) + ".h5");
  auto r = run("pack " + scene.string() + " --quiet --output " + packed.string());
  REQUIRE(r.code == 0);
  CHECK(r.output.find("porosity") != std::string::npos);
  const fs::path second = fs::temp_directory_path() / ("fjdem_cli_reload_" + std::to_string(getpid()) + ".h5");
  r = run("run " + scene.string() + " --quiet --set specimen.load_from='\"" + packed.string() + "\"' --output " +
          second.string());
  CHECK(r.code == 0);
  CHECK(fs::exists(second));
  fs::remove(packed);
  fs::remove(second);
}

TEST_CASE("every scene shipped in scenes/ is valid", "[cli][scenes]") {
  int checked = 0;
  for (const auto& entry : fs::recursive_directory_iterator(std::string(FJDEM_SOURCE_DIR) + "/scenes")) {
    if (entry.path().extension() != ".toml") continue;
    // calibrate_*.toml are targets files for `fjdem calibrate`, not scenes.
    if (entry.path().filename().string().rfind("calibrate_", 0) == 0) continue;
    INFO(entry.path().string());
    const auto r = run("check " + entry.path().string());
    CHECK(r.code == 0);
    ++checked;
  }
  CHECK(checked >= 6);
}

TEST_CASE("fjdem calibrate writes a fragment that, with the scene, reproduces the run it reports", "[cli][calibration]") {
  // One full-specimen run (budget 1): the fragment must carry what shapes the model, the
  // calibrated keys and the `set` keys (bonds per element, E0 over a given strain), and leave
  // out the instruments (AE), so that `fjdem run SCENE --set-file FRAGMENT` is that run again.
  const fs::path dir = fs::temp_directory_path() / ("fjdem_cli_calibrate_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";
  const auto targets = write_scene("targets.toml",
                                   "scene = \"" + scene + "\"\n"
                                   "set = [\"flat_joint.bonding=\\\"element\\\"\", \"loading.compaction_strain=2e-3\", "
                                   "\"acoustic_emission.enabled=false\"]\n"
                                   "[targets]\nmodulus = 1e9\n"
                                   "[[free]]\nkey = \"material.effective_modulus\"\nmin = 5e8\nmax = 1e10\nstart = 2.5e9\n"
                                   "[budget]\nruns = 1\n[output]\nprefix = \"" + (dir / "cal").string() + "\"\n");
  auto r = run("calibrate " + targets.string());
  INFO(r.output);
  REQUIRE((r.code == 0 || r.code == 1));
  std::ifstream in(dir / "cal_fragment.toml");
  std::stringstream text;
  text << in.rdbuf();
  const std::string fragment = text.str();
  CHECK(fragment.find("bonding = \"element\"") != std::string::npos);
  CHECK(fragment.find("compaction_strain = 2e-3") != std::string::npos);
  CHECK(fragment.find("effective_modulus = 2.5e+09") != std::string::npos);
  CHECK(fragment.find("acoustic_emission") == std::string::npos);
  // The reported E of the run, "modulus 1.234e+09 (target ...": the same run again gives it.
  const auto at = fragment.find(": modulus ");
  REQUIRE(at != std::string::npos);
  const double reported = std::strtod(fragment.c_str() + at + 10, nullptr);
  r = run("run " + scene + " --quiet --set-file " + (dir / "cal_fragment.toml").string() + " --set specimen.load_from='\"" +
          (dir / "cal_runs" / "full_specimen.h5").string() + "\"' --output " + (dir / "again.h5").string());
  REQUIRE(r.code == 0);
  const auto row = fjdem::read_table((dir / "again.h5").string(), "curve_analysis");
  REQUIRE(row.count("modulus") == 1);
  const double again = row.at("modulus").back();
  CHECK(again == Approx(reported).epsilon(1e-3));
  fs::remove_all(dir);
}
