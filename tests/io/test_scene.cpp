// The scene parser: defaults, types, ranges, error messages, --set overrides and the resolved
// parameters. Parsed numbers are compared exactly: a decimal in the file reads to the nearest
// double, and resolved_parameters prints doubles with enough digits to read back the same one.
#include <catch2/catch.hpp>

#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "core/errors.hpp"
#include "io/scene.hpp"

using fjdem::InputError;
using fjdem::parse_scene;
using fjdem::resolved_parameters;
using fjdem::Scene;

namespace {

// The InputError message parsing `text` gives, or "" when it parses.
std::string error_of(const std::string& text, const std::vector<std::string>& overrides = {}) {
  try {
    parse_scene(text, "scene.toml", overrides);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

std::string as_toml(const std::vector<std::pair<std::string, std::string>>& resolved) {
  std::string text;
  for (const auto& [key, value] : resolved) text += key + " = " + value + "\n";
  return text;
}

}  // namespace

TEST_CASE("an empty scene file gives the defaults of scene.hpp", "[scene]") {
  Scene scene = parse_scene("", "empty.toml");
  CHECK(resolved_parameters(scene) == resolved_parameters(Scene{}));
  CHECK(scene.dimension == 2);
  CHECK(scene.specimen.shape == "rectangle");
  CHECK(scene.material.density == 2500.0);
  CHECK(scene.loading.mode == "none");
  CHECK(scene.output.file == "fjdem_run.h5");
  CHECK(scene.source_name == "empty.toml");
  CHECK(scene.source_text.empty());
  CHECK(scene.overrides.empty());
}

TEST_CASE("values of every type are read from their tables", "[scene]") {
  const std::string text = R"(
title = "red bed, triaxial"
dimension = 3
seed = 42

[specimen]
shape = "prism"
width = 0.04
depth = 0.03
height = 0.08
mean_radius = 0.5e-3
expansion_steps = 1000
remove_floaters = true
load_from = "packed.h5"

[material]
density = 2650.5

[time]
gravity = [0.0, 0.0, -9.81]
force_dt = true

[loading]
mode = "triaxial"
confining_stress = 5e6
max_confinement_steps = 0

[output]
file = "out.h5"
frame_interval = 500
)";
  Scene scene = parse_scene(text, "scene.toml");
  CHECK(scene.title == "red bed, triaxial");
  CHECK(scene.dimension == 3);
  CHECK(scene.seed == 42);
  CHECK(scene.specimen.shape == "prism");
  CHECK(scene.specimen.width == 0.04);
  CHECK(scene.specimen.depth == 0.03);
  CHECK(scene.specimen.height == 0.08);
  CHECK(scene.specimen.mean_radius == 0.5e-3);
  CHECK(scene.specimen.expansion_steps == 1000);
  CHECK(scene.specimen.remove_floaters);
  CHECK(scene.specimen.load_from == "packed.h5");
  CHECK(scene.material.density == 2650.5);
  CHECK(scene.time.gravity == std::array<double, 3>{0.0, 0.0, -9.81});
  CHECK(scene.time.force_dt);
  CHECK(scene.loading.mode == "triaxial");
  CHECK(scene.loading.confining_stress == 5e6);
  CHECK(scene.loading.max_confinement_steps == 0);
  CHECK(scene.output.file == "out.h5");
  CHECK(scene.output.frame_interval == 500);
  CHECK(scene.material.friction == 0.3);  // not given: the default
  CHECK(scene.source_text == text);
}

TEST_CASE("2D gravity fills the first two components and zeroes the third", "[scene]") {
  Scene scene = parse_scene("[time]\ngravity = [1, -9.81]\n", "scene.toml");
  CHECK(scene.time.gravity == std::array<double, 3>{1.0, -9.81, 0.0});
}

TEST_CASE("an integer is accepted where a number is expected", "[scene]") {
  Scene scene = parse_scene("[material]\ndensity = 2600\n", "scene.toml");
  CHECK(scene.material.density == 2600.0);
}

TEST_CASE("a float is rejected where an integer is expected", "[scene]") {
  std::string message = error_of("[specimen]\nexpansion_steps = 10.0\n");
  CHECK(message == "scene.toml:2: specimen.expansion_steps = 10.0: must be an integer >= 1");
  CHECK_THAT(error_of("seed = 1.5\n"), Catch::Contains("seed = 1.5: must be an integer >= 0"));
}

TEST_CASE("a string where a number is expected is rejected", "[scene]") {
  CHECK(error_of("[material]\n\ndensity = \"heavy\"\n") ==
        "scene.toml:3: material.density = \"heavy\": must be a number > 0 (kg/m^3)");
  CHECK_THAT(error_of("[time]\nforce_dt = 1\n"),
             Catch::Contains("time.force_dt = 1: must be true or false"));
}

TEST_CASE("an unknown key is reported with its line and the keys allowed there", "[scene]") {
  std::string message = error_of("# comment\n[specimen]\nwidht = 0.05\n");
  CHECK_THAT(message, Catch::StartsWith("scene.toml:3: specimen.widht = 0.05: unknown key"));
  CHECK_THAT(message, Catch::Contains("shape, width, depth, height, mean_radius"));
  CHECK(message.find('\n') == std::string::npos);

  std::string top = error_of("titel = \"x\"\n");
  CHECK_THAT(top, Catch::StartsWith("scene.toml:1: titel = \"x\": unknown key"));
  CHECK_THAT(top, Catch::Contains("title, dimension, seed, [specimen]"));
}

TEST_CASE("an unknown table is reported with its line and the tables allowed", "[scene]") {
  std::string message = error_of("seed = 3\n\n[specimens]\nwidth = 0.05\n");
  CHECK_THAT(message, Catch::StartsWith("scene.toml:3: [specimens]: unknown table"));
  CHECK_THAT(message, Catch::Contains("[specimen], [material], [flat_joint], [damping], [time], [walls], "
                                      "[loading], [output]"));
  CHECK_THAT(error_of("specimen = 5\n"),
             Catch::Contains("scene.toml:1: specimen = 5: must be a table [specimen]"));
}

TEST_CASE("an out-of-range value is reported with key, line, value and allowed range",
          "[scene]") {
  CHECK(error_of("[material]\ndensity = -5\n") ==
        "scene.toml:2: material.density = -5: must be a number > 0 (kg/m^3)");
  CHECK(error_of("[specimen]\nporosity = 1.0\n") ==
        "scene.toml:2: specimen.porosity = 1.0: must be a number in (0, 1)");
  CHECK(error_of("[damping]\nlocal = 1\n") ==
        "scene.toml:2: damping.local = 1: must be a number in [0, 1)");
  CHECK(error_of("dimension = 4\n") == "scene.toml:1: dimension = 4: must be an integer in [2, 3]");
  CHECK(error_of("[time]\ndt = nan\n") ==
        "scene.toml:2: time.dt = nan: must be a number >= 0 (s)");
  CHECK(error_of("[loading]\nmode = \"biaxial\"\n") ==
        "scene.toml:2: loading.mode = \"biaxial\": must be one of none|uniaxial|triaxial|brazilian");
  CHECK(error_of("[output]\nfile = \"\"\n") ==
        "scene.toml:2: output.file = \"\": must be a non-empty string");
  CHECK(error_of("[faults]\nenergy_error_limit = -0.1\n") ==
        "scene.toml:2: faults.energy_error_limit = -0.1: must be a number >= 0");
  CHECK(error_of("[faults]\nenergy_error_limit = 0\n").empty());  // 0 switches the check off
  CHECK_THAT(error_of("[output]\nsample_interval = 3000000000\n"),
             Catch::Contains("output.sample_interval = 3000000000: must be an integer >= 1"));
}

TEST_CASE("TOML syntax errors report the line", "[scene]") {
  std::string message = error_of("seed = 1\n[material]\ndensity = = 3\n");
  CHECK_THAT(message, Catch::StartsWith("scene.toml:3: TOML syntax error: "));
}

TEST_CASE("overrides given with --set are applied and win over the file", "[scene]") {
  const std::string text = "[loading]\nmode = \"triaxial\"\nconfining_stress = 1e6\n";
  Scene scene = parse_scene(text, "scene.toml",
                            {"loading.confining_stress=3e6", "dimension = 3",
                             "specimen.shape=cylinder", "time.gravity=[0, 0, -9.81]",
                             "title=\"a \\\"quoted\\\" title\"", "seed=7", "seed=8"});
  CHECK(scene.loading.confining_stress == 3e6);
  CHECK(scene.loading.mode == "triaxial");
  CHECK(scene.dimension == 3);
  CHECK(scene.specimen.shape == "cylinder");  // a bare word is taken as a string
  CHECK(scene.time.gravity == std::array<double, 3>{0.0, 0.0, -9.81});
  CHECK(scene.title == "a \"quoted\" title");
  CHECK(scene.seed == 8);  // the last one wins
  CHECK(scene.overrides.size() == 7);
  CHECK(scene.source_text == text);
}

TEST_CASE("errors in --set overrides say --set", "[scene]") {
  CHECK(error_of("[material]\ndensity = 2000\n", {"material.density=-5"}) ==
        "--set: material.density = -5: must be a number > 0 (kg/m^3)");
  CHECK_THAT(error_of("", {"material.densty=5"}),
             Catch::StartsWith("--set: material.densty = 5: unknown key"));
  CHECK_THAT(error_of("", {"foo.bar=1"}), Catch::StartsWith("--set: [foo]: unknown table"));
  CHECK_THAT(error_of("", {"specimen.expansion_steps=ten"}),
             Catch::Contains("--set: specimen.expansion_steps = \"ten\": must be an integer"));
  CHECK_THAT(error_of("", {"material.density"}), Catch::StartsWith("--set \"material.density\""));
  CHECK_THAT(error_of("", {"=5"}), Catch::Contains("expected key=value"));
  CHECK_THAT(error_of("", {"material..density=5"}), Catch::Contains("expected key=value"));
}

TEST_CASE("the specimen shape must suit the dimension", "[scene]") {
  CHECK(error_of("dimension = 3\n") ==
        "scene.toml: specimen.shape = \"rectangle\" (default): must be one of cylinder|prism in "
        "3D (dimension = 3, scene.toml:1)");
  CHECK(error_of("[specimen]\nshape = \"cylinder\"\n") ==
        "scene.toml:2: specimen.shape = \"cylinder\": must be rectangle in 2D "
        "(dimension = 2, default)");
  CHECK_THAT(error_of("[specimen]\nshape = \"sphere\"\n"),
             Catch::Contains("must be one of rectangle|cylinder|prism"));
  CHECK_NOTHROW(parse_scene("dimension = 3\n[specimen]\nshape = \"cylinder\"\n", "s.toml"));
}

TEST_CASE("cross-key checks name both keys", "[scene]") {
  CHECK_THAT(error_of("[time]\ngravity = [0, 0, -9.81]\n"),
             Catch::Contains("time.gravity = [0, 0, -9.81]") && Catch::Contains("dimension = 2"));
  CHECK_THAT(error_of("[time]\ngravity = [0, 0, -9.81, 1]\n"),
             Catch::Contains("must be an array of 2 or 3 numbers (m/s^2)"));
  CHECK(error_of("[loading]\nmode = \"triaxial\"\n") ==
        "scene.toml: loading.confining_stress = 0.0 (default): must be > 0 (Pa) for a triaxial "
        "test (loading.mode = \"triaxial\", scene.toml:2)");
  // 0.1 m tall but only 0.004 m wide: 0.42 mm radii fit fewer than 10 across.
  CHECK(error_of("[specimen]\nwidth = 0.004\n") ==
        "scene.toml: specimen.mean_radius = 0.00042 (default): must be <= 0.0004 m so that the "
        "specimen is at least 10 radii across (specimen.width = 0.004, scene.toml:2)");
  CHECK_THAT(error_of("dimension = 3\n[specimen]\nshape = \"prism\"\ndepth = 0.001\n"),
             Catch::Contains("specimen.depth = 0.001"));
  CHECK_NOTHROW(parse_scene("[specimen]\nwidth = 0.0042\n", "s.toml"));  // exactly 10 across
}

TEST_CASE("resolved parameters list every key once and read back to the same scene",
          "[scene]") {
  Scene scene = parse_scene(R"(
title = "tricky \"title\"\nwith a newline"
dimension = 3
seed = 18446744073709551
[specimen]
shape = "cylinder"
width = 0.1
mean_radius = 0.000523456789012345
[material]
effective_modulus = 3.3e9
[time]
gravity = [0.1, 0.2, 0.30000000000000004]
[loading]
mode = "uniaxial"
)",
                            "scene.toml");
  auto resolved = resolved_parameters(scene);

  std::map<std::string, int> count;
  for (const auto& [key, value] : resolved) ++count[key];
  for (const auto& [key, n] : count) {
    INFO(key);
    CHECK(n == 1);
  }
  // every key of scene.hpp: 57 of the core, 3 of the adaptive loading and specimen.packing_modulus, 3 of [fabric], 9 of
  // [acoustic_emission], 16 of [membrane], [dic] and loading.lateral, 3 of [checkpoint], 3 of [faults]
  CHECK(resolved.size() == 57 + 4 + 3 + 9 + 16 + 3 + 3);
  for (const char* key : {"title", "dimension", "seed", "specimen.shape", "specimen.load_from",
                          "material.radius_multiplier", "damping.viscous", "time.gravity",
                          "walls.lateral_friction", "loading.quasi_static_limit",
                          "output.progress_interval"})
    CHECK(count.count(key) == 1);
  CHECK(resolved.front() == std::make_pair(std::string("title"),
                                           std::string("\"tricky \\\"title\\\"\\nwith a newline\"")));
  CHECK(count.count("source_text") == 0);

  std::map<std::string, std::string> value(resolved.begin(), resolved.end());
  CHECK(value["seed"] == "18446744073709551");
  CHECK(value["specimen.width"] == "0.1");
  CHECK(value["material.effective_modulus"] == "3300000000.0");
  CHECK(value["time.gravity"] == "[0.1, 0.2, 0.30000000000000004]");
  CHECK(value["specimen.remove_floaters"] == "false");

  Scene again = parse_scene(as_toml(resolved), "resolved.toml");
  CHECK(resolved_parameters(again) == resolved);
  CHECK(again.specimen.mean_radius == scene.specimen.mean_radius);
  CHECK(again.title == scene.title);

  // The defaults read back too.
  auto defaults = resolved_parameters(Scene{});
  CHECK(resolved_parameters(parse_scene(as_toml(defaults), "defaults.toml")) == defaults);
}

TEST_CASE("load_scene reads a file and names a missing one", "[scene]") {
  const std::string path = "fjdem_test_scene.toml";
  {
    std::ofstream out(path);
    out << "[material]\ndensity = -1\n";
  }
  CHECK_THROWS_WITH(fjdem::load_scene(path), Catch::StartsWith(path + ":2: material.density"));
  Scene scene = fjdem::load_scene(path, {"material.density=2700"});
  CHECK(scene.material.density == 2700.0);
  CHECK(scene.source_name == path);
  CHECK(scene.source_text == "[material]\ndensity = -1\n");
  std::remove(path.c_str());

  CHECK_THROWS_AS(fjdem::load_scene("no/such/scene.toml"), InputError);
  CHECK_THROWS_WITH(fjdem::load_scene("no/such/scene.toml"), Catch::Contains("no/such/scene.toml"));
}

#ifdef FJDEM_SOURCE_DIR
TEST_CASE("docs/scene.md lists every key with its default", "[scene][docs]") {
  std::ifstream in(std::string(FJDEM_SOURCE_DIR) + "/docs/scene.md");
  REQUIRE(in);
  std::map<std::string, std::string> row;  // "`key`" -> its table row
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("| `", 0) != 0) continue;
    auto end = line.find('`', 3);
    row[line.substr(3, end - 3)] = line;
  }
  for (const auto& [key, value] : resolved_parameters(Scene{})) {
    INFO(key);
    REQUIRE(row.count(key) == 1);
    CHECK_THAT(row[key], Catch::Contains("| `" + value + "` |"));
  }
}
#endif
