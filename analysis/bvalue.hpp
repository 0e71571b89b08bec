// Statistics of an acoustic-emission catalogue (spec: acoustic-emission.md, Catalogue
// statistics): magnitude histogram and cumulative counts, the Gutenberg-Richter b-value by
// maximum likelihood (Aki-Utsu, Shi-Bolt error) above Mc from maximum curvature and by least
// squares on the cumulative curve, b per damage stage and over a sliding window of events, the
// R-value distribution and the source types per stage. Written to the run file at the end of the
// run (the one source of every b a report shows), printed by `fjdem ae` and the run summary,
// written as CSV next to the run.
#pragma once
#include <string>
#include <vector>

#include "analysis/ae_catalogue.hpp"

namespace fjdem {

// Bins are centred on multiples of the bin width: bin k holds round(M / dM) = k.
struct MagnitudeBin {
  double magnitude = 0;  // bin centre
  long count = 0;        // events in the bin
  long cumulative = 0;   // N(>= M): events in this bin and above
};
std::vector<MagnitudeBin> magnitude_histogram(const std::vector<double>& magnitudes, double bin);
// Mc by maximum curvature: the centre of the fullest bin (the lower one on a tie); NaN when empty.
double completeness_magnitude(const std::vector<MagnitudeBin>& histogram);

struct BValueFit {
  bool valid = false;
  double b = 0, error = 0;  // error: Shi-Bolt standard error (maximum likelihood); 0 for least squares
  double a = 0;             // log10 N(>= Mc) + b Mc (ML); the intercept (least squares)
  double mc = 0;
  long events = 0;          // events with M >= Mc used
};
// b = log10(e) / (mean(M) - (Mc - dM/2)) over the binned magnitudes M >= Mc (Aki 1965, Utsu 1966),
// error 2.30 b^2 sqrt(sum (M - mean)^2 / (n (n - 1))) (Shi and Bolt 1982). Valid from
// kMinEventsForB events.
constexpr long kMinEventsForB = 10;
BValueFit b_value_max_likelihood(const std::vector<double>& magnitudes, double mc, double bin);
// Least squares of log10 N(>= M) over the bins M >= Mc with N > 0 (at least 3 bins).
BValueFit b_value_least_squares(const std::vector<MagnitudeBin>& histogram, double mc);

struct WindowBValue {
  long first_event = 0, last_event = 0;  // ids of the first and last event of the window
  double time_from = 0, time_to = 0;     // first-crack times of those events, s
  double axial_strain_to = 0;            // at the last event
  BValueFit b;
};

struct RValueBin {
  double from = 0, to = 0;  // R-value bounds
  long count = 0;
  double cumulative = 0;    // fraction of events with R <= to
};
std::vector<RValueBin> r_value_histogram(const std::vector<double>& r_values, double width);

struct StageStatistics {
  int stage = 0;  // 0: before loading / not analysed, 1..6
  std::string name;
  long events = 0, tensile = 0, shear = 0, compressive = 0;
  BValueFit b;  // above the catalogue's Mc
};

struct AeStatistics {
  bool enabled = false;
  long events = 0;
  int peak_held = 0;        // the most events held on the device at once (acoustic_emission.event_capacity)
  long with_magnitude = 0;  // events with M0 > 0 (the rest have no finite Mw)
  double bin = 0.1;
  int window = 0;
  double mw_min = 0, mw_max = 0;
  double mc = 0;
  BValueFit max_likelihood, least_squares;
  // Before the peak (stages 1-5), with its own Mc: the precursor catalogue, free of the
  // post-peak cascade of large events.
  BValueFit pre_peak;
  // Events of more source particles than the store's former fixed limit (kAeFormerSourceLimit):
  // the ones it would have cut, and their share of the cracks; and the largest event's sources.
  long beyond_former_limit = 0;
  double beyond_former_limit_crack_share = 0;
  int largest_sources = 0;
  long tensile = 0, shear = 0, compressive = 0;
  std::vector<MagnitudeBin> magnitudes;
  std::vector<WindowBValue> windows;  // windows of `window` events with M >= Mc, shifted by window / 10
  std::vector<RValueBin> r_values;
  std::vector<StageStatistics> stages;  // 0..6
};

AeStatistics analyse_catalogue(const std::vector<AeEvent>& events, double bin, int window);

// The estimates of b that the run file holds (/ae_b_values, docs/output.md) and every report
// prints, each named by its estimator and its window of events, so that no reader recomputes one.
enum BEstimator { kMaxLikelihood = 1, kLeastSquares = 2 };  // Aki-Utsu; least squares on log10 N(>= M)
constexpr int kWholeCatalogue = -1;  // window codes; 1..6 a damage stage (with the whole catalogue's Mc)
constexpr int kBeforePeak = 0;       // stages 1-5, with their own Mc
struct BValueEstimate {
  int estimator = kMaxLikelihood;
  int window = kWholeCatalogue;
  BValueFit fit;
};
// Whole catalogue (maximum likelihood, least squares), before the peak, stages 1..6.
std::vector<BValueEstimate> b_value_estimates(const AeStatistics& s);
const char* b_estimator_name(int estimator);
std::string b_window_name(int window);
// The value with its uncertainty and Mc, e.g. "1.149 +- 0.088 (Shi-Bolt standard error; Mc -6.50
// by maximum curvature, 139 events >= Mc)"; least squares says that it has no error estimate.
std::string describe_b(const BValueEstimate& e);
// "b, <window>, <estimator>: <describe_b>", one line of the run summary and of `fjdem ae`.
std::string b_line(const BValueEstimate& e);

// Rows of the run file's /ae_b_values, /ae_b_windows and /ae_magnitudes (docs/output.md), also the
// CSV files of `fjdem ae`. b and b_error are NaN where no fit; b_error NaN for least squares.
const std::vector<std::string>& b_value_columns();
std::vector<double> b_value_row(const BValueEstimate& e);
const std::vector<std::string>& b_window_columns();
std::vector<double> b_window_row(const WindowBValue& w);
const std::vector<std::string>& magnitude_columns();
std::vector<double> magnitude_row(const MagnitudeBin& bin);

// The tables `fjdem ae` prints.
std::string format_ae_statistics(const AeStatistics& s);
// A few lines for the run summary.
std::string format_ae_summary(const AeStatistics& s);
// <stem>_ae_catalogue.csv, _ae_magnitudes.csv, _ae_bvalue.csv, _ae_bvalue_window.csv, _ae_rvalues.csv,
// _ae_stages.csv;
// returns the paths written.
std::vector<std::string> write_ae_csv(const AeStatistics& s, const std::vector<AeEvent>& events, const std::string& stem);


}  // namespace fjdem
