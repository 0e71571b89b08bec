// The acoustic-emission catalogue on the host: event analysis (eigenvectors, M0, R), the
// ae_events table and its reading back, damage stages, and the b-value estimators against
// synthetic Gutenberg-Richter catalogues (spec: acoustic-emission.md, What must be tested).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <vector>

#include "analysis/ae_catalogue.hpp"
#include "core/errors.hpp"
#include "kernels/acoustic_emission.hpp"
#include "analysis/bvalue.hpp"
#include "analysis/fabric.hpp"
#include "io/output.hpp"
#include "io/run_tables.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

// n magnitudes of a Gutenberg-Richter law with slope b above mmin: M - mmin is exponential with
// rate b ln 10.
std::vector<double> gutenberg_richter(double b, double mmin, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> excess(b * std::log(10.0));
  std::vector<double> m(n);
  for (double& x : m) x = mmin + excess(rng);
  return m;
}

AeEvent event_with(long id, double mw, int type, int stage, double time) {
  AeEvent e;
  e.id = id;
  e.first_step = id * 10;
  e.first_time = time;
  e.mw = mw;
  e.m0 = std::pow(10.0, 1.5 * (mw + 6.0));
  e.source_type = type;
  e.r_value = type == kTensileSource ? 40.0 : type == kCompressiveSource ? -40.0 : 0.0;
  e.damage_stage = stage;
  e.axial_strain = 1e-3 * stage;
  return e;
}

}  // namespace

TEST_CASE("the Aki-Utsu b-value recovers b = 0.8, 1.0 and 1.5 of synthetic catalogues within its error", "[ae][bvalue]") {
  // Magnitudes start half a bin below Mc = -3.0, the bin centre, as binned data of a complete
  // catalogue do; 2000 events give a Shi-Bolt error of about b / sqrt(2000).
  for (double b : {0.8, 1.0, 1.5}) {
    INFO("b = " << b);
    const auto m = gutenberg_richter(b, -3.05, 2000, 11);
    const auto histogram = magnitude_histogram(m, 0.1);
    const double mc = completeness_magnitude(histogram);
    CHECK(mc == Approx(-3.0));  // the fullest bin is the first one of a complete GR catalogue
    const BValueFit fit = b_value_max_likelihood(m, mc, 0.1);
    REQUIRE(fit.valid);
    CHECK(fit.events == 2000);
    CHECK(fit.error == Approx(b / std::sqrt(2000.0)).epsilon(0.1));  // Shi-Bolt ~ b / sqrt(n)
    // One draw lies within two standard errors with 95 % probability (this seed: within one).
    CHECK(std::fabs(fit.b - b) < 2 * fit.error);
    // Least squares on the cumulative curve: a second, rougher estimate (its tail is noisy).
    const BValueFit lsq = b_value_least_squares(histogram, mc);
    REQUIRE(lsq.valid);
    CHECK(lsq.b == Approx(b).epsilon(0.15));
  }
}

TEST_CASE("the spread of Aki-Utsu estimates over many catalogues is the Shi-Bolt standard error", "[ae][bvalue]") {
  const double b = 1.0;
  const int catalogues = 300, n = 400;
  double sum = 0, sum2 = 0, error = 0;
  for (int k = 0; k < catalogues; ++k) {
    const auto fit = b_value_max_likelihood(gutenberg_richter(b, -2.05, n, 100 + k), -2.0, 0.1);
    sum += fit.b;
    sum2 += fit.b * fit.b;
    error += fit.error;
  }
  const double mean = sum / catalogues, spread = std::sqrt(sum2 / catalogues - mean * mean);
  // The mean carries the estimator's small-sample bias b/n and the binning bias (< 1 % at
  // b dM = 0.1); the spread of 300 estimates is known to about 1 / sqrt(2 x 300) = 4 %.
  CHECK(mean == Approx(b).epsilon(0.02));
  CHECK(spread == Approx(error / catalogues).epsilon(0.12));
}

TEST_CASE("magnitude histogram counts per bin and cumulatively, Mc is the fullest bin", "[ae][bvalue]") {
  const std::vector<double> m = {-1.04, -1.0, -0.96, -0.94, -0.8, -0.5, std::nan(""), -INFINITY};
  const auto h = magnitude_histogram(m, 0.1);
  REQUIRE(h.size() == 6);  // -1.0 .. -0.5
  CHECK(h[0].magnitude == Approx(-1.0));
  CHECK(h[0].count == 3);  // -1.04, -1.0, -0.96 round to -1.0
  CHECK(h[1].count == 1);
  CHECK(h[0].cumulative == 6);  // non-finite magnitudes are left out
  CHECK(h[5].cumulative == 1);
  CHECK(completeness_magnitude(h) == Approx(-1.0));
}

TEST_CASE("R-value histogram and its cumulative distribution", "[ae][bvalue]") {
  const auto h = r_value_histogram({-42.86, 0.0, 5.0, 42.86, 100.0, std::nan("")}, 10.0);
  REQUIRE(h.size() == 20);
  CHECK(h[5].from == Approx(-50.0));
  CHECK(h[5].count == 1);
  CHECK(h[10].count == 2);  // [0, 10)
  CHECK(h[19].count == 1);  // R = 100 in the last bin
  CHECK(h[19].cumulative == Approx(1.0));
  CHECK(h[9].cumulative == Approx(0.2));
}

TEST_CASE("an event's tensor gives its eigenvalues, eigenvectors, M0, Mw and R", "[ae][catalogue]") {
  AeEventRecord r;
  r.id = 4;
  // A pure shear double couple in the x-y plane: m_xy = m.
  const double m = 2.5e3;
  r.tensor[kMxy] = m;
  r.m0 = scalar_moment_of(r.tensor);
  const AeEvent e = analyse_event(r, AeClassification{});
  CHECK(e.eigenvalues[0] == Approx(m));
  CHECK(e.eigenvalues[1] == Approx(0.0).margin(1e-9));
  CHECK(e.eigenvalues[2] == Approx(-m));
  CHECK(e.m0 == Approx(m));  // sqrt((m^2 + m^2) / 2)
  CHECK(e.mw == Approx(2.0 / 3.0 * std::log10(m) - 6.0));
  CHECK(e.r_value == Approx(0.0).margin(1e-9));
  CHECK(e.source_type == kShearSource);
  // m1 along (1, 1) / sqrt 2, m3 along (1, -1) / sqrt 2 (sign: the largest component positive).
  CHECK(e.eigenvectors[0][0] == Approx(std::sqrt(0.5)));
  CHECK(e.eigenvectors[0][1] == Approx(std::sqrt(0.5)));
  CHECK(std::fabs(e.eigenvectors[2][1]) == Approx(std::sqrt(0.5)));
  CHECK(e.eigenvectors[2][0] * e.eigenvectors[2][1] < 0);
}

TEST_CASE("events get the damage stage of their axial strain, interpolated between samples", "[ae][catalogue]") {
  StrainHistory h;
  h.add(100, 0.0);
  h.add(300, 2e-3);
  CHECK(std::isnan(h.at(99)));  // before loading
  CHECK(h.at(200) == Approx(1e-3));
  CHECK(h.at(400) == Approx(2e-3));
  CurveAnalysis curve;
  curve.valid = true;
  for (int s = 0; s < 6; ++s) {
    DamageStage st;
    st.strain_from = 1e-3 * s;
    st.strain_to = 1e-3 * (s + 1);
    curve.stages.push_back(st);
  }
  CHECK(damage_stage_of(0.5e-3, curve) == 1);
  CHECK(damage_stage_of(2.5e-3, curve) == 3);
  CHECK(damage_stage_of(9e-3, curve) == 6);
  CHECK(damage_stage_of(std::nan(""), curve) == 0);
  curve.valid = false;
  CHECK(damage_stage_of(2.5e-3, curve) == 0);
}

TEST_CASE("the ae_events table reads back event by event, with the stage column rewritten at the end", "[ae][catalogue][output]") {
  const auto path = fjdem::testing::scratch("ae_table.h5").string();
  AeEventRecord r;
  r.id = 7;
  r.first_step = 1200;
  r.first_time = 3.5e-4;
  r.peak_step = 1210;
  r.centre[0] = 0.01;
  r.centre[1] = 0.02;
  r.tensor[kMxx] = 3.0;
  r.tensor[kMyy] = -1.0;
  r.tensor[kMxy] = 0.5;
  r.m0 = scalar_moment_of(r.tensor);
  r.tension_cracks = 3;
  r.shear_cracks = 1;
  r.sources = 6;
  AeEvent e = analyse_event(r, AeClassification{});
  e.axial_strain = 1.5e-3;
  {
    OutputFile out(path, Scene{}, RunInfo{});
    out.define_table("ae_events", ae_event_columns());
    out.start();
    out.append_row("ae_events", ae_event_row(e));
    out.append_row("ae_events", ae_event_row(e));
    out.overwrite_column("ae_events", "damage_stage", {4.0, 5.0});
  }
  const auto events = ae_events_from_columns(read_table(path, "ae_events"));
  REQUIRE(events.size() == 2);
  const AeEvent& back = events[0];
  CHECK(back.id == 7);
  CHECK(back.first_step == 1200);
  CHECK(back.peak_step == 1210);
  CHECK(back.position[1] == 0.02);
  CHECK(back.tensor == e.tensor);
  CHECK(back.eigenvalues == e.eigenvalues);
  CHECK(back.eigenvectors == e.eigenvectors);
  CHECK(back.m0 == e.m0);
  CHECK(back.r_value == e.r_value);
  CHECK(back.source_type == e.source_type);
  CHECK(back.tension_cracks == 3);
  CHECK(back.sources == 6);
  CHECK(back.axial_strain == 1.5e-3);
  CHECK(back.damage_stage == 4);
  CHECK(events[1].damage_stage == 5);
  CHECK_THROWS_AS(read_table(path, "no_such_table"), InputError);
}

TEST_CASE("catalogue statistics: b per stage, sliding windows and source types per stage", "[ae][bvalue]") {
  std::vector<AeEvent> events;
  const auto m = gutenberg_richter(1.0, -3.05, 1200, 5);
  for (size_t k = 0; k < m.size(); ++k) {
    const int stage = 1 + static_cast<int>(k / 200);  // 200 events in each of the six stages
    const int type = k % 4 == 0 ? kTensileSource : k % 4 == 1 ? kCompressiveSource : kShearSource;
    events.push_back(event_with(static_cast<long>(k), m[k], type, stage, 1e-5 * k));
  }
  const AeStatistics s = analyse_catalogue(events, 0.1, 200);
  CHECK(s.events == 1200);
  CHECK(s.tensile == 300);
  CHECK(s.compressive == 300);
  CHECK(s.shear == 600);
  CHECK(s.mc == Approx(-3.0));
  REQUIRE(s.stages.size() == 7);
  for (int stage = 1; stage <= 6; ++stage) {
    CHECK(s.stages[stage].events == 200);
    CHECK(s.stages[stage].tensile == 50);
    CHECK(s.stages[stage].b.valid);
  }
  // Windows of 200 events shifted by 20: (1200 - 200) / 20 + 1.
  CHECK(s.windows.size() == 51);
  CHECK(s.windows.front().first_event == 0);
  CHECK(s.windows.back().last_event == 1199);
  const std::string text = format_ae_statistics(s);
  CHECK_THAT(text, Catch::Contains("b, whole catalogue, maximum likelihood: "));
  CHECK_THAT(text, Catch::Contains("post-peak failure"));
}

TEST_CASE("fjdem ae prints the statistics of a run's catalogue and writes them as CSV beside it", "[ae][cli]") {
  const auto path = fjdem::testing::scratch("ae_run.h5");
  {
    Scene scene;
    scene.acoustic_emission.window_events = 50;
    OutputFile out(path.string(), scene, RunInfo{});
    out.define_table("ae_events", ae_event_columns());
    out.start();
    const auto m = gutenberg_richter(1.2, -2.55, 300, 9);
    for (size_t k = 0; k < m.size(); ++k)
      out.append_row("ae_events", ae_event_row(event_with(static_cast<long>(k), m[k], kShearSource, 2, 1e-5 * k)));
  }
  const auto result = fjdem::testing::run_command(std::string(FJDEM_BINARY) + " ae " + path.string());
  INFO(result.output);
  REQUIRE(result.code == 0);
  CHECK_THAT(result.output, Catch::Contains("300 events"));
  CHECK_THAT(result.output, Catch::Contains("sliding windows of 50 events"));
  const std::string stem = (path.parent_path() / path.stem()).string();
  for (const char* csv : {"_ae_catalogue.csv", "_ae_magnitudes.csv", "_ae_bvalue.csv", "_ae_bvalue_window.csv",
                          "_ae_rvalues.csv", "_ae_stages.csv"}) {
    INFO(csv);
    std::ifstream in(stem + csv);
    CHECK(in.good());
  }
  const auto missing = fjdem::testing::run_command(std::string(FJDEM_BINARY) + " ae " + path.string() + ".none");
  CHECK(missing.code == 2);
}

TEST_CASE("fjdem ae shows the fabric of the loading stage only, and its last sample", "[ae][fabric][cli]") {
  std::map<std::string, std::vector<double>> table;
  const double nan = std::nan("");
  table["axial_strain"] = {nan, nan, 0.0, 0.001, 0.002, 0.003, 0.004};  // two isotropic-stage samples first
  for (const char* c : {"all", "bonded", "unbonded"}) {
    table[std::string(c) + "_a"] = {9, 9, 0.01, 0.02, 0.03, 0.04, 0.05};
    table[std::string(c) + "_b"] = {9, 9, 0.1, 0.2, 0.3, 0.4, 0.5};
  }
  table["all_a_force"] = {9, 9, 1, 1, 1, 1, 1};
  const std::string text2 = format_fabric_series(table, 2, 2);  // every 2nd of 5 samples, then the last
  INFO(text2);
  CHECK_THAT(text2, !Catch::Contains("9.0000"));  // no sample from before loading
  CHECK(std::count(text2.begin(), text2.end(), '\n') == 2 + 3);
  CHECK_THAT(text2, Catch::Contains("0.0500"));
  CHECK_THAT(text2, !Catch::Contains("b all"));
  const std::string text3 = format_fabric_series(table, 3, 2);
  CHECK_THAT(text3, Catch::Contains("b all"));
  CHECK_THAT(text3, Catch::Contains("0.5000"));
}

TEST_CASE("b before the peak uses its own Mc: a pile of large post-peak events does not hide it", "[ae][bvalue]") {
  // 1000 Gutenberg-Richter events (b = 1) spread over stages 1-5, then 600 post-peak events of one
  // large magnitude and 40 source particles: the whole catalogue's Mc lands on the pile.
  std::vector<AeEvent> events;
  const auto m = gutenberg_richter(1.0, -7.05, 1000, 21);
  for (size_t k = 0; k < m.size(); ++k)
    events.push_back(event_with(static_cast<long>(k), m[k], kTensileSource, 1 + static_cast<int>(k % 5), 1e-5 * k));
  for (int k = 0; k < 600; ++k) {
    AeEvent e = event_with(1000 + k, -5.0, kShearSource, 6, 1e-2 + 1e-5 * k);
    e.sources = 40 + k % 2;  // over the former limit of 32
    e.shear_cracks = 30;
    events.push_back(e);
  }
  events[0].tension_cracks = 9000;  // the large events hold 18000 of 27000 cracks
  events[1].sources = kAeFormerSourceLimit;  // at the former limit, not over it
  const AeStatistics s = analyse_catalogue(events, 0.1, 200);
  CHECK(s.mc == Approx(-5.0));
  REQUIRE(s.pre_peak.valid);
  CHECK(s.pre_peak.mc == Approx(-7.0));
  CHECK(s.pre_peak.events == 1000);
  CHECK(std::fabs(s.pre_peak.b - 1.0) < 2 * s.pre_peak.error);  // 95 % band of one draw
  CHECK(s.beyond_former_limit == 600);
  CHECK(s.beyond_former_limit_crack_share == Approx(18000.0 / 27000.0));
  CHECK(s.largest_sources == 41);
}

namespace {

// The fits of a table's rows as analyse_catalogue made them: every value the same double (NaN
// where there is no fit), since the table is written from those very numbers.
void check_rows(const std::map<std::string, std::vector<double>>& table, const std::vector<std::string>& columns,
                const std::vector<std::vector<double>>& rows) {
  for (size_t c = 0; c < columns.size(); ++c) {
    INFO("column " << columns[c]);
    REQUIRE(table.at(columns[c]).size() == rows.size());
    for (size_t r = 0; r < rows.size(); ++r) {
      const double written = table.at(columns[c])[r], expected = rows[r][c];
      INFO("row " << r << ": " << written << " against " << expected);
      CHECK((written == expected || (std::isnan(written) && std::isnan(expected))));
    }
  }
}

}  // namespace

TEST_CASE("each b-value row names its estimator and window and holds analyse_catalogue's fit", "[ae][bvalue]") {
  std::vector<AeEvent> events;
  const auto m = gutenberg_richter(1.0, -3.05, 1200, 5);
  for (size_t k = 0; k < m.size(); ++k)  // five events in stage 1 (too few for a b), the rest in 2..6
    events.push_back(event_with(static_cast<long>(k), m[k], kTensileSource, k < 5 ? 1 : 2 + static_cast<int>(k % 5),
                                1e-5 * k));
  const AeStatistics s = analyse_catalogue(events, 0.1, 200);
  const auto estimates = b_value_estimates(s);
  REQUIRE(estimates.size() == 9);
  const std::vector<std::pair<int, int>> codes = {{kMaxLikelihood, kWholeCatalogue}, {kLeastSquares, kWholeCatalogue},
                                                  {kMaxLikelihood, kBeforePeak}, {kMaxLikelihood, 1}, {kMaxLikelihood, 2},
                                                  {kMaxLikelihood, 3}, {kMaxLikelihood, 4}, {kMaxLikelihood, 5},
                                                  {kMaxLikelihood, 6}};
  for (size_t k = 0; k < codes.size(); ++k) {
    CHECK(estimates[k].estimator == codes[k].first);
    CHECK(estimates[k].window == codes[k].second);
  }
  const auto whole = b_value_row(estimates[0]), squares = b_value_row(estimates[1]);
  CHECK(whole == std::vector<double>{1, -1, s.mc, s.max_likelihood.b, s.max_likelihood.error, s.max_likelihood.a,
                                     static_cast<double>(s.max_likelihood.events)});
  CHECK(squares[3] == s.least_squares.b);
  CHECK(std::isnan(squares[4]));  // least squares has no standard error
  CHECK(b_value_row(estimates[2])[2] == s.pre_peak.mc);
  for (int stage = 1; stage <= 6; ++stage) {
    const auto row = b_value_row(estimates[2 + stage]);
    CHECK(row[2] == s.mc);  // per stage with the whole catalogue's Mc
    CHECK(row[6] == s.stages[stage].b.events);
    if (stage == 1) CHECK(std::isnan(row[3]));
    else CHECK(row[3] == s.stages[stage].b.b);
  }
  REQUIRE(!s.windows.empty());
  CHECK(b_window_row(s.windows.back())[6] == s.windows.back().b.b);

  CHECK_THAT(b_line(estimates[0]), Catch::StartsWith("b, whole catalogue, maximum likelihood: ") &&
                                       Catch::Contains("Shi-Bolt standard error; Mc -3.00"));
  CHECK_THAT(b_line(estimates[1]), Catch::Contains("least squares: ") && Catch::Contains("no error estimate"));
  CHECK_THAT(b_line(estimates[3]), Catch::Contains("stage 1 compaction") && Catch::Contains("fewer than 10"));
  // The run summary and `fjdem ae` print the same lines.
  for (const auto& text : {format_ae_summary(s), format_ae_statistics(s)})
    for (int k = 0; k < 3; ++k) CHECK_THAT(text, Catch::Contains(b_line(estimates[k])));
}

TEST_CASE("a run writes the b-values, windows and magnitudes that analyse_catalogue finds in its catalogue",
          "[ae][bvalue][output]") {
  const auto path = fjdem::testing::scratch("bvalue_tables_run.h5");
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";
  const auto run = fjdem::testing::run_command(std::string(FJDEM_BINARY) + " run " + scene +
                                               " --quiet --set acoustic_emission.enabled=true"
                                               " --set acoustic_emission.window_events=40 -o " + path.string());
  INFO(run.output);
  REQUIRE(run.code == 0);
  // The damage stages are known only at the end: the catalogue as written then, analysed again.
  const auto events = ae_events_from_columns(read_table(path.string(), "ae_events"));
  const AeStatistics s = analyse_catalogue(events, 0.1, 40);
  REQUIRE(s.windows.size() > 5);  // the scene gives ~140 events above Mc: several windows of 40
  std::vector<std::vector<double>> b_rows, window_rows, magnitude_rows;
  long staged_fits = 0;
  for (const auto& e : b_value_estimates(s)) {
    b_rows.push_back(b_value_row(e));
    staged_fits += e.window >= 1 && e.fit.valid;
  }
  CHECK(staged_fits >= 3);  // stages with a b, so that the stage column is tested
  for (const auto& w : s.windows) window_rows.push_back(b_window_row(w));
  for (const auto& b : s.magnitudes) magnitude_rows.push_back(magnitude_row(b));
  check_rows(read_table(path.string(), "ae_b_values"), b_value_columns(), b_rows);
  check_rows(read_table(path.string(), "ae_b_windows"), b_window_columns(), window_rows);
  check_rows(read_table(path.string(), "ae_magnitudes"), magnitude_columns(), magnitude_rows);
  // The run's printed summary says the same.
  CHECK_THAT(run.output, Catch::Contains("AE " + b_line(b_value_estimates(s)[0])));
}
