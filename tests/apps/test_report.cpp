// `fjdem export` and `fjdem report` on a small run: the CSV files hold every table with its
// header and rows, and the report draws its figures (non-empty PNG files) and writes a summary.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tests/support.hpp"

namespace {

using fjdem::testing::read_column;
using fjdem::testing::run_command;
using fjdem::testing::scratch;
namespace fs = std::filesystem;

// A small run with frames, acoustic emission and fabric, so that every figure that a run without
// membrane can have is drawn. One per process (ctest runs each test case in its own).
const fs::path& small_run() {
  static const fs::path h5 = [] {
    const auto path = scratch("report_run.h5");
    const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";
    const auto result = run_command(std::string(FJDEM_BINARY) + " run " + scene +
                                    " --quiet --set output.frame_interval=1000 --set loading.max_axial_strain=0.012"
                                    " --set acoustic_emission.enabled=true --set fabric.enabled=true -o " +
                                    path.string());
    INFO(result.output);
    REQUIRE(result.code == 0);
    return path;
  }();
  return h5;
}

std::vector<std::string> lines_of(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

bool is_png(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  char signature[8] = {};
  in.read(signature, 8);
  return in.gcount() == 8 && std::string(signature + 1, 3) == "PNG";
}

}  // namespace

TEST_CASE("fjdem export writes every table as CSV with its header and all its rows", "[export]") {
  const auto h5 = small_run();
  const auto result = run_command(std::string(FJDEM_BINARY) + " export " + h5.string());
  INFO(result.output);
  REQUIRE(result.code == 0);
  const std::string stem = (h5.parent_path() / h5.stem()).string();
  for (const char* table : {"time_series", "cracks", "curve_analysis", "damage_stages", "ae_events", "fabric"}) {
    const fs::path csv = stem + "_" + table + ".csv";
    INFO(csv);
    REQUIRE(fs::exists(csv));
    CHECK(!fs::exists(csv.string() + ".tmp"));
    const auto lines = lines_of(csv);
    REQUIRE(!lines.empty());
    // The header names the columns; as many lines follow as the table has rows.
    const std::string first_column = lines.front().substr(0, lines.front().find(','));
    const auto column = read_column(h5.string(), std::string("/") + table + "/" + first_column);
    CHECK(lines.size() == column.size() + 1);
    if (std::string(table) == "time_series") {
      CHECK(lines.front().rfind("step,time,axial_strain", 0) == 0);
      // Values are written so that they read back as the same doubles.
      const auto time = read_column(h5.string(), "/time_series/time");
      std::istringstream row(lines.back());
      std::string step, value;
      std::getline(row, step, ',');
      std::getline(row, value, ',');
      CHECK(std::stod(value) == time.back());
    }
  }
  CHECK(run_command(std::string(FJDEM_BINARY) + " export /nonexistent/run.h5").code == 2);
}

TEST_CASE("fjdem report draws the figures and the summary of a run", "[report]") {
  if (run_command("/usr/bin/python3 -c 'import h5py, matplotlib'").code != 0) {
    // scripts/setup.sh installs python3-h5py and python3-matplotlib; CI must have them.
    const char* ci = std::getenv("CI");
    if (ci != nullptr && std::string(ci) == "true") FAIL("CI without /usr/bin/python3 h5py and matplotlib");
    WARN("skipped: /usr/bin/python3 lacks h5py or matplotlib (apt-get install python3-h5py python3-matplotlib)");
    return;
  }
  const auto h5 = small_run();
  const auto result = run_command(std::string(FJDEM_BINARY) + " report " + h5.string());
  INFO(result.output);
  REQUIRE(result.code == 0);
  const fs::path folder = (h5.parent_path() / h5.stem()).string() + "_report";
  for (const char* figure : {"stress_strain.png", "volumetric_strain.png", "damage_map.png", "magnitudes.png",
                             "r_values.png", "roses.png", "fabric.png"}) {
    const fs::path png = folder / figure;
    INFO(png);
    REQUIRE(fs::exists(png));
    CHECK(fs::file_size(png) > 10000);  // a drawn figure, not an empty canvas (those are ~2 kB)
    CHECK(is_png(png));
  }
  const auto summary = lines_of(folder / "summary.md");
  REQUIRE(!summary.empty());
  CHECK(summary.front().rfind("# fjdem report", 0) == 0);
  std::string text;
  for (const auto& line : summary) text += line + "\n";
  CHECK(text.find("## Damage stages") != std::string::npos);
  CHECK(text.find("accelerated cracking") != std::string::npos);
  CHECK(text.find("Virtual DIC: no /dic") != std::string::npos);  // skipped, with its reason
  CHECK(fs::exists(folder / "index.html"));
}
