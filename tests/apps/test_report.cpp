// `fjdem export` and `fjdem report` on a small run: the CSV files hold every table with its
// header and rows, the report draws its figures (non-empty PNG files) and writes a summary with the
// whole-process table, and its b-values are those of `fjdem ae` and of the run summary.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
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

struct SmallRun {
  fs::path h5;
  std::string output;  // what `fjdem run` printed: its summary
};

// A small run with frames, acoustic emission (windows of 40 events, so that the ~140 events above
// Mc of this scene make a sliding b) and fabric, so that every figure that a run without membrane
// or DIC can have is drawn; with_dic adds the virtual DIC. One per process (ctest runs each test
// case in its own).
SmallRun make_small_run(bool with_dic) {
  SmallRun run{scratch(with_dic ? "report_dic_run.h5" : "report_run.h5"), ""};
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";
  const auto result = run_command(std::string(FJDEM_BINARY) + " run " + scene +
                                  " --quiet --set output.frame_interval=1000 --set loading.max_axial_strain=0.012"
                                  " --set acoustic_emission.enabled=true --set acoustic_emission.window_events=40"
                                  " --set fabric.enabled=true" + (with_dic ? " --set dic.enabled=true" : "") + " -o " +
                                  run.h5.string());
  INFO(result.output);
  REQUIRE(result.code == 0);
  run.output = result.output;
  return run;
}

const SmallRun& small_run() {
  static const SmallRun run = make_small_run(false);
  return run;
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
  const auto h5 = small_run().h5;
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

namespace {

// /usr/bin/python3 with h5py and matplotlib, or the test is skipped with a warning (fails on CI).
bool report_can_run() {
  if (run_command("/usr/bin/python3 -c 'import h5py, matplotlib'").code == 0) return true;
  // scripts/setup.sh installs python3-h5py and python3-matplotlib; CI must have them.
  const char* ci = std::getenv("CI");
  if (ci != nullptr && std::string(ci) == "true") FAIL("CI without /usr/bin/python3 h5py and matplotlib");
  WARN("skipped: /usr/bin/python3 lacks h5py or matplotlib (apt-get install python3-h5py python3-matplotlib)");
  return false;
}

// `fjdem report` of the run; the text of its summary.md, and its folder.
std::string report_summary(const fs::path& h5, fs::path& folder) {
  const auto result = run_command(std::string(FJDEM_BINARY) + " report " + h5.string());
  INFO(result.output);
  REQUIRE(result.code == 0);
  folder = (h5.parent_path() / h5.stem()).string() + "_report";
  const auto summary = lines_of(folder / "summary.md");
  REQUIRE(!summary.empty());
  CHECK(summary.front().rfind("# fjdem report", 0) == 0);
  std::string text;
  for (const auto& line : summary) text += line + "\n";
  return text;
}

// The rest of the line after `label` and the separator that follows it (": " or " | ").
std::string after_label(const std::string& text, const std::string& label) {
  const auto at = text.find(label);
  if (at == std::string::npos) return "";
  const auto from = text.find_first_not_of(":| ", at + label.size());
  return text.substr(from, text.find('\n', from) - from);
}

// b and its error ("1.149 +- 0.088 (...)", or "1.193 (...)" without error: NaN).
std::pair<double, double> parse_b(const std::string& value) {
  char* end = nullptr;
  const double b = std::strtod(value.c_str(), &end);
  const std::string rest(end);
  return {b, rest.rfind(" +- ", 0) == 0 ? std::strtod(rest.c_str() + 4, nullptr) : std::nan("")};
}

}  // namespace

TEST_CASE("fjdem report draws the figures and the summary of a run", "[report]") {
  if (!report_can_run()) return;
  fs::path folder;
  const std::string text = report_summary(small_run().h5, folder);
  for (const char* figure : {"stress_strain.png", "volumetric_strain.png", "damage_map.png", "magnitudes.png",
                             "b_value.png", "r_values.png", "roses.png", "fabric.png", "whole_process.png"}) {
    const fs::path png = folder / figure;
    INFO(png);
    REQUIRE(fs::exists(png));
    CHECK(fs::file_size(png) > 10000);  // a drawn figure, not an empty canvas (those are ~2 kB)
    CHECK(is_png(png));
  }
  CHECK(text.find("## Damage stages") != std::string::npos);
  CHECK(text.find("accelerated cracking") != std::string::npos);
  CHECK(text.find("Virtual DIC: no /dic") != std::string::npos);  // skipped, with its reason
  // The whole-process table: internal indices per stage; without DIC, S and the correlation left out, said why.
  CHECK(text.find("## Whole process") != std::string::npos);
  CHECK(text.find("| 5 accelerated cracking |") != std::string::npos);
  CHECK(text.find("AE rate [events per 0.1 % axial strain]") != std::string::npos);
  CHECK(text.find("fabric a_f (all contacts) at the end") != std::string::npos);
  CHECK(text.find("S at the end") == std::string::npos);
  CHECK(text.find("Whole process, surface index S and its correlation") != std::string::npos);
  CHECK(fs::exists(folder / "index.html"));
}

TEST_CASE("the report's b-values are those that fjdem ae and the run summary print for the same file", "[report][ae]") {
  if (!report_can_run()) return;
  fs::path folder;
  const std::string report = report_summary(small_run().h5, folder);
  const auto ae = run_command(std::string(FJDEM_BINARY) + " ae " + small_run().h5.string());
  REQUIRE(ae.code == 0);
  for (const std::string label : {"b, whole catalogue, maximum likelihood", "b, whole catalogue, least squares",
                                  "b, before the peak (stages 1-5, own Mc), maximum likelihood"}) {
    INFO(label << "\nreport: " << after_label(report, label) << "\nfjdem ae: " << after_label(ae.output, label));
    const auto [b, error] = parse_b(after_label(report, label));
    REQUIRE(std::isfinite(b));
    CHECK(parse_b(after_label(ae.output, label)).first == b);
    CHECK(parse_b(after_label(small_run().output, "AE " + label)).first == b);
    const bool least_squares = label.find("least squares") != std::string::npos;
    CHECK(std::isnan(error) == least_squares);  // the maximum-likelihood b has its Shi-Bolt error, least squares none
    if (!least_squares) CHECK(parse_b(after_label(ae.output, label)).second == error);
  }
  // Per stage: the report's cell ("0.974 +- 0.092") ends the stage's line of `fjdem ae`.
  const std::string row = report.substr(report.find("| 6 | post-peak failure |"));
  const std::string line = row.substr(0, row.find('\n') - 2);
  const std::string cell = line.substr(line.rfind("| ") + 2);
  INFO("report: " << line);
  REQUIRE(std::isfinite(parse_b(cell).second));
  const auto at = ae.output.find("6 post-peak failure");
  REQUIRE(at != std::string::npos);
  const std::string ae_line = ae.output.substr(at, ae.output.find('\n', at) - at);
  CHECK_THAT(ae_line, Catch::EndsWith(cell));
}

TEST_CASE("fjdem report with the virtual DIC puts S next to the internal indices per stage and correlates them",
          "[report][dic]") {
  if (!report_can_run()) return;
  fs::path folder;
  const std::string text = report_summary(make_small_run(true).h5, folder);
  CHECK(fs::file_size(folder / "whole_process.png") > 10000);
  CHECK(text.find("S growth over the stage") != std::string::npos);
  CHECK(text.find("### Internal against surface indices") != std::string::npos);
  CHECK(text.find("Whole process, surface index S") == std::string::npos);
  // Pearson and Spearman of S against the cumulative AE count: coefficients in [-1, 1].
  const auto cells = after_label(text, "| cumulative AE events");
  double evaluations = 0, pearson = 0, spearman = 0;
  REQUIRE(std::sscanf(cells.c_str(), "%lf | %lf | %lf", &evaluations, &pearson, &spearman) == 3);
  CHECK(evaluations > 10);
  CHECK(std::fabs(pearson) <= 1.0);
  CHECK(std::fabs(spearman) <= 1.0);
  // Both grow through the test: S and the AE count rise together.
  CHECK(spearman > 0.5);
}
