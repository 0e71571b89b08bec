#include "analysis/bvalue.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/errors.hpp"
#include "analysis/fabric.hpp"

namespace fjdem {

namespace {

// Bin index of a magnitude: bins centred on multiples of the width.
long bin_index(double m, double bin) { return std::lround(m / bin); }

std::vector<double> finite_magnitudes(const std::vector<AeEvent>& events) {
  std::vector<double> m;
  for (const auto& e : events)
    if (std::isfinite(e.mw)) m.push_back(e.mw);
  return m;
}

bool above_completeness(double m, double mc, double bin) {
  return std::isfinite(m) && bin_index(m, bin) >= bin_index(mc, bin);
}

}  // namespace

std::vector<MagnitudeBin> magnitude_histogram(const std::vector<double>& magnitudes, double bin) {
  std::vector<MagnitudeBin> out;
  long lo = 0, hi = -1;
  for (double m : magnitudes) {
    if (!std::isfinite(m)) continue;
    const long k = bin_index(m, bin);
    if (hi < lo) lo = hi = k;
    lo = std::min(lo, k);
    hi = std::max(hi, k);
  }
  if (hi < lo) return out;
  out.resize(static_cast<size_t>(hi - lo + 1));
  for (long k = lo; k <= hi; ++k) out[k - lo].magnitude = k * bin;
  for (double m : magnitudes)
    if (std::isfinite(m)) ++out[bin_index(m, bin) - lo].count;
  long above = 0;
  for (size_t i = out.size(); i-- > 0;) {
    above += out[i].count;
    out[i].cumulative = above;
  }
  return out;
}

double completeness_magnitude(const std::vector<MagnitudeBin>& histogram) {
  if (histogram.empty()) return std::nan("");
  size_t mode = 0;
  for (size_t i = 1; i < histogram.size(); ++i)
    if (histogram[i].count > histogram[mode].count) mode = i;
  return histogram[mode].magnitude;
}

BValueFit b_value_max_likelihood(const std::vector<double>& magnitudes, double mc, double bin) {
  BValueFit f;
  f.mc = mc;
  if (!std::isfinite(mc)) return f;
  std::vector<double> used;
  for (double m : magnitudes)
    if (above_completeness(m, mc, bin)) used.push_back(bin_index(m, bin) * bin);
  f.events = static_cast<long>(used.size());
  if (f.events < kMinEventsForB) return f;
  double mean = 0;
  for (double m : used) mean += m;
  mean /= used.size();
  const double mc_binned = bin_index(mc, bin) * bin;
  const double excess = mean - (mc_binned - 0.5 * bin);
  if (!(excess > 0)) return f;
  double spread = 0;
  for (double m : used) spread += (m - mean) * (m - mean);
  const double n = static_cast<double>(used.size());
  f.b = std::log10(std::exp(1.0)) / excess;
  f.error = 2.30 * f.b * f.b * std::sqrt(spread / (n * (n - 1)));
  f.a = std::log10(n) + f.b * mc_binned;
  f.valid = true;
  return f;
}

BValueFit b_value_least_squares(const std::vector<MagnitudeBin>& histogram, double mc) {
  BValueFit f;
  f.mc = mc;
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (const auto& b : histogram) {
    if (b.magnitude < mc - 1e-9 || b.cumulative <= 0) continue;
    const double y = std::log10(static_cast<double>(b.cumulative));
    sx += b.magnitude;
    sy += y;
    sxx += b.magnitude * b.magnitude;
    sxy += b.magnitude * y;
    ++n;
    f.events = std::max(f.events, b.cumulative);
  }
  const double d = n * sxx - sx * sx;
  if (n < 3 || !(d > 0)) return f;
  const double slope = (n * sxy - sx * sy) / d;
  f.b = -slope;
  f.a = (sy - slope * sx) / n;
  f.valid = true;
  return f;
}

std::vector<RValueBin> r_value_histogram(const std::vector<double>& r_values, double width) {
  std::vector<RValueBin> out;
  const int bins = static_cast<int>(std::ceil(200.0 / width - 1e-9));
  for (int k = 0; k < bins; ++k) out.push_back({-100.0 + k * width, std::min(100.0, -100.0 + (k + 1) * width), 0, 0.0});
  long total = 0;
  for (double r : r_values) {
    if (std::isnan(r)) continue;
    const int k = std::clamp(static_cast<int>(std::floor((r + 100.0) / width)), 0, bins - 1);
    ++out[k].count;
    ++total;
  }
  long below = 0;
  for (auto& b : out) {
    below += b.count;
    b.cumulative = total > 0 ? static_cast<double>(below) / total : 0.0;
  }
  return out;
}

AeStatistics analyse_catalogue(const std::vector<AeEvent>& events, double bin, int window) {
  AeStatistics s;
  s.enabled = true;
  s.events = static_cast<long>(events.size());
  s.bin = bin;
  s.window = window;
  const auto magnitudes = finite_magnitudes(events);
  s.with_magnitude = static_cast<long>(magnitudes.size());
  if (!magnitudes.empty()) {
    s.mw_min = *std::min_element(magnitudes.begin(), magnitudes.end());
    s.mw_max = *std::max_element(magnitudes.begin(), magnitudes.end());
  }
  s.magnitudes = magnitude_histogram(magnitudes, bin);
  s.mc = completeness_magnitude(s.magnitudes);
  s.max_likelihood = b_value_max_likelihood(magnitudes, s.mc, bin);
  s.least_squares = b_value_least_squares(s.magnitudes, s.mc);

  std::vector<double> before_peak;
  long cracks = 0, beyond_cracks = 0;
  for (const auto& e : events) {
    if (e.damage_stage >= 1 && e.damage_stage <= 5 && e.m0 > 0) before_peak.push_back(e.mw);
    cracks += e.tension_cracks + e.shear_cracks;
    s.largest_sources = std::max(s.largest_sources, e.sources);
    if (e.sources > kAeFormerSourceLimit) {
      ++s.beyond_former_limit;
      beyond_cracks += e.tension_cracks + e.shear_cracks;
    }
  }
  s.beyond_former_limit_crack_share = cracks > 0 ? static_cast<double>(beyond_cracks) / cracks : 0.0;
  s.pre_peak = b_value_max_likelihood(before_peak, completeness_magnitude(magnitude_histogram(before_peak, bin)), bin);

  std::vector<double> r;
  for (const auto& e : events) {
    r.push_back(e.r_value);
    s.tensile += e.source_type == kTensileSource;
    s.shear += e.source_type == kShearSource;
    s.compressive += e.source_type == kCompressiveSource;
  }
  s.r_values = r_value_histogram(r, 10.0);

  const auto& names = damage_stage_names();
  for (int stage = 0; stage <= static_cast<int>(names.size()); ++stage) {
    StageStatistics st;
    st.stage = stage;
    st.name = stage == 0 ? "before loading / not staged" : names[stage - 1];
    std::vector<double> m;
    for (const auto& e : events) {
      if (e.damage_stage != stage) continue;
      ++st.events;
      st.tensile += e.source_type == kTensileSource;
      st.shear += e.source_type == kShearSource;
      st.compressive += e.source_type == kCompressiveSource;
      m.push_back(e.mw);
    }
    st.b = b_value_max_likelihood(m, s.mc, bin);
    s.stages.push_back(st);
  }

  // Sliding windows over the complete part of the catalogue, in creation (first-crack) order.
  std::vector<const AeEvent*> complete;
  for (const auto& e : events)
    if (above_completeness(e.mw, s.mc, bin)) complete.push_back(&e);
  // The catalogue is written in batches of closed events: a long event can follow younger ones.
  std::stable_sort(complete.begin(), complete.end(), [](const AeEvent* a, const AeEvent* b) { return a->id < b->id; });
  const size_t n = static_cast<size_t>(std::max(window, 1));
  const size_t shift = std::max<size_t>(1, n / 10);
  for (size_t from = 0; window > 0 && from + n <= complete.size(); from += shift) {
    WindowBValue w;
    w.first_event = complete[from]->id;
    w.last_event = complete[from + n - 1]->id;
    w.time_from = complete[from]->first_time;
    w.time_to = complete[from + n - 1]->first_time;
    w.axial_strain_to = complete[from + n - 1]->axial_strain;
    std::vector<double> m;
    for (size_t k = from; k < from + n; ++k) m.push_back(complete[k]->mw);
    w.b = b_value_max_likelihood(m, s.mc, bin);
    s.windows.push_back(w);
  }
  return s;
}

namespace {

// A maximum-likelihood b in a table whose header names its estimator, Mc and error.
std::string b_text(const BValueFit& b) {
  if (!b.valid) return "-";
  char text[64];
  std::snprintf(text, sizeof text, "%.3f +- %.3f", b.b, b.error);
  return text;
}

double share(long part, long total) { return total > 0 ? 100.0 * part / total : 0.0; }

double value_or_nan(bool valid, double value) { return valid ? value : std::nan(""); }

}  // namespace

std::vector<BValueEstimate> b_value_estimates(const AeStatistics& s) {
  std::vector<BValueEstimate> out = {{kMaxLikelihood, kWholeCatalogue, s.max_likelihood},
                                     {kLeastSquares, kWholeCatalogue, s.least_squares},
                                     {kMaxLikelihood, kBeforePeak, s.pre_peak}};
  for (const auto& st : s.stages)
    if (st.stage >= 1) out.push_back({kMaxLikelihood, st.stage, st.b});
  return out;
}

const char* b_estimator_name(int estimator) {
  return estimator == kLeastSquares ? "least squares" : "maximum likelihood";
}

std::string b_window_name(int window) {
  if (window == kWholeCatalogue) return "whole catalogue";
  if (window == kBeforePeak) return "before the peak (stages 1-5, own Mc)";
  const auto& names = damage_stage_names();
  const bool named = window >= 1 && window <= static_cast<int>(names.size());
  return "stage " + std::to_string(window) + (named ? " " + names[window - 1] : std::string());
}

std::string describe_b(const BValueEstimate& e) {
  const BValueFit& f = e.fit;
  char text[160];
  if (!std::isfinite(f.mc)) return "- (no event with a magnitude)";
  if (e.estimator == kLeastSquares) {
    if (f.valid) std::snprintf(text, sizeof text, "%.3f (no error estimate; fit over the bins >= Mc %.2f)", f.b, f.mc);
    else std::snprintf(text, sizeof text, "- (fewer than 3 bins >= Mc %.2f)", f.mc);
  } else if (f.valid) {
    std::snprintf(text, sizeof text, "%.3f +- %.3f (Shi-Bolt standard error; Mc %.2f by maximum curvature, %ld events >= Mc)",
                  f.b, f.error, f.mc, f.events);
  } else {
    std::snprintf(text, sizeof text, "- (%ld events >= Mc %.2f, fewer than %ld)", f.events, f.mc, kMinEventsForB);
  }
  return text;
}

std::string b_line(const BValueEstimate& e) {
  return "b, " + b_window_name(e.window) + ", " + b_estimator_name(e.estimator) + ": " + describe_b(e);
}

const std::vector<std::string>& b_value_columns() {
  static const std::vector<std::string> columns = {"estimator", "window", "mc", "b", "b_error", "a", "events"};
  return columns;
}

std::vector<double> b_value_row(const BValueEstimate& e) {
  const BValueFit& f = e.fit;
  return {static_cast<double>(e.estimator), static_cast<double>(e.window), f.mc, value_or_nan(f.valid, f.b),
          value_or_nan(f.valid && e.estimator == kMaxLikelihood, f.error), value_or_nan(f.valid, f.a),
          static_cast<double>(f.events)};
}

const std::vector<std::string>& b_window_columns() {
  static const std::vector<std::string> columns = {"first_event", "last_event", "time_from", "time_to", "axial_strain_to",
                                                   "mc", "b", "b_error", "events"};
  return columns;
}

std::vector<double> b_window_row(const WindowBValue& w) {
  return {static_cast<double>(w.first_event), static_cast<double>(w.last_event), w.time_from, w.time_to, w.axial_strain_to,
          w.b.mc, value_or_nan(w.b.valid, w.b.b), value_or_nan(w.b.valid, w.b.error), static_cast<double>(w.b.events)};
}

const std::vector<std::string>& magnitude_columns() {
  static const std::vector<std::string> columns = {"magnitude", "count", "cumulative"};
  return columns;
}

std::vector<double> magnitude_row(const MagnitudeBin& bin) {
  return {bin.magnitude, static_cast<double>(bin.count), static_cast<double>(bin.cumulative)};
}

std::string format_ae_summary(const AeStatistics& s) {
  std::ostringstream o;
  char line[256];
  std::snprintf(line, sizeof line, "  %-32s %ld (at most %d held at once)\n", "AE events", s.events, s.peak_held);
  o << line;
  if (s.with_magnitude > 0) {
    std::snprintf(line, sizeof line, "  %-32s %.2f to %.2f\n", "AE Mw range", s.mw_min, s.mw_max);
    o << line;
  }
  for (const auto& e : b_value_estimates(s))
    if (e.window <= kBeforePeak) o << "  AE " << b_line(e) << "\n";
  std::snprintf(line, sizeof line, "  %-32s %.1f / %.1f / %.1f %%\n", "AE tensile / shear / compressive", share(s.tensile, s.events),
                share(s.shear, s.events), share(s.compressive, s.events));
  o << line;
  const std::string beyond_label = "AE events over " + std::to_string(kAeFormerSourceLimit) + " sources";
  std::snprintf(line, sizeof line, "  %-32s %ld (%.1f %% of the cracks; largest %d)\n", beyond_label.c_str(),
                s.beyond_former_limit, 100.0 * s.beyond_former_limit_crack_share, s.largest_sources);
  o << line;
  return o.str();
}

std::string format_ae_statistics(const AeStatistics& s) {
  std::ostringstream o;
  char line[256];
  o << "acoustic-emission catalogue: " << s.events << " events (" << s.with_magnitude << " with M0 > 0)\n";
  if (s.with_magnitude > 0) {
    std::snprintf(line, sizeof line, "  Mw %.3f to %.3f, bin %.3g; Mc (maximum curvature) %.2f\n", s.mw_min, s.mw_max, s.bin,
                  s.mc);
    o << line;
  }
  for (const auto& e : b_value_estimates(s))
    if (e.window <= kBeforePeak) o << "  " << b_line(e) << "\n";
  std::snprintf(line, sizeof line,
                "  events of more than %d source particles (the store's former limit, which cut them): %ld, holding "
                "%.1f %% of the cracks; the largest has %d\n",
                kAeFormerSourceLimit, s.beyond_former_limit, 100.0 * s.beyond_former_limit_crack_share,
                s.largest_sources);
  o << line;
  std::snprintf(line, sizeof line, "  sources: tensile %ld (%.1f %%), shear %ld (%.1f %%), compressive %ld (%.1f %%)\n",
                s.tensile, share(s.tensile, s.events), s.shear, share(s.shear, s.events), s.compressive,
                share(s.compressive, s.events));
  o << line;

  o << "\nmagnitudes:\n      Mw     count   N(>=M)\n";
  for (const auto& b : s.magnitudes) {
    std::snprintf(line, sizeof line, "  %6.2f  %8ld  %8ld\n", b.magnitude, b.count, b.cumulative);
    o << line;
  }

  std::snprintf(line, sizeof line, "\nb per damage stage: maximum likelihood over M >= Mc %.2f of the whole catalogue, "
                "+- Shi-Bolt standard error:\n", s.mc);
  o << line << "  stage                          events  tensile    shear  compr.   b\n";
  for (const auto& st : s.stages) {
    if (st.events == 0 && st.stage == 0) continue;
    std::snprintf(line, sizeof line, "  %d %-28s %7ld  %7ld  %7ld  %6ld   %s\n", st.stage, st.name.c_str(), st.events, st.tensile,
                  st.shear, st.compressive, b_text(st.b).c_str());
    o << line;
  }

  std::snprintf(line, sizeof line, "\nb over sliding windows of %d events >= Mc (shift %d): maximum likelihood, Mc %.2f of the "
                "whole catalogue, +- Shi-Bolt standard error:\n", s.window, std::max(1, s.window / 10), s.mc);
  o << line << "  events         time to [s]   axial strain   b\n";
  for (const auto& w : s.windows) {
    std::snprintf(line, sizeof line, "  %5ld-%-6ld  %12.5g   %12.5g   %s\n", w.first_event, w.last_event, w.time_to,
                  w.axial_strain_to, b_text(w.b).c_str());
    o << line;
  }
  if (s.windows.empty()) o << "  (fewer events above Mc than one window)\n";

  o << "\nR-values:\n      from      to   count   P(R <= to)\n";
  for (const auto& b : s.r_values) {
    std::snprintf(line, sizeof line, "  %8.1f %7.1f  %6ld   %8.4f\n", b.from, b.to, b.count, b.cumulative);
    o << line;
  }
  return o.str();
}

namespace {

std::ofstream open_csv(const std::string& path) {
  std::ofstream out(path);
  if (!out) throw RuntimeError("cannot write " + path);
  out.precision(17);
  return out;
}

void write_csv_row(std::ofstream& out, const std::vector<double>& row) {
  for (std::size_t k = 0; k < row.size(); ++k) out << (k ? "," : "") << row[k];
}

void write_csv_header(std::ofstream& out, const std::vector<std::string>& columns) {
  for (std::size_t k = 0; k < columns.size(); ++k) out << (k ? "," : "") << columns[k];
}

}  // namespace

std::vector<std::string> write_ae_csv(const AeStatistics& s, const std::vector<AeEvent>& events, const std::string& stem) {
  std::vector<std::string> paths;
  {
    paths.push_back(stem + "_ae_catalogue.csv");
    auto out = open_csv(paths.back());
    out << "id,first_time,first_step,x,y,z,m0,mw,r_value,source_type,tension_cracks,shear_cracks,axial_strain,damage_stage\n";
    for (const auto& e : events)
      out << e.id << ',' << e.first_time << ',' << e.first_step << ',' << e.position[0] << ',' << e.position[1] << ','
          << e.position[2] << ',' << e.m0 << ',' << e.mw << ',' << e.r_value << ',' << source_type_name(e.source_type)
          << ',' << e.tension_cracks << ',' << e.shear_cracks << ',' << e.axial_strain << ',' << e.damage_stage << '\n';
  }
  {
    paths.push_back(stem + "_ae_magnitudes.csv");
    auto out = open_csv(paths.back());
    write_csv_header(out, magnitude_columns());
    out << '\n';
    for (const auto& b : s.magnitudes) {
      write_csv_row(out, magnitude_row(b));
      out << '\n';
    }
  }
  {
    paths.push_back(stem + "_ae_bvalue_window.csv");
    auto out = open_csv(paths.back());
    write_csv_header(out, b_window_columns());
    out << '\n';
    for (const auto& w : s.windows) {
      write_csv_row(out, b_window_row(w));
      out << '\n';
    }
  }
  {
    paths.push_back(stem + "_ae_rvalues.csv");
    auto out = open_csv(paths.back());
    out << "r_from,r_to,count,cumulative_fraction\n";
    for (const auto& b : s.r_values) out << b.from << ',' << b.to << ',' << b.count << ',' << b.cumulative << '\n';
  }
  {
    paths.push_back(stem + "_ae_stages.csv");
    auto out = open_csv(paths.back());
    out << "stage,name,events,tensile,shear,compressive,mc,b,b_error,events_above_mc\n";
    for (const auto& st : s.stages)
      out << st.stage << ",\"" << st.name << "\"," << st.events << ',' << st.tensile << ',' << st.shear << ','
          << st.compressive << ',' << st.b.mc << ',' << value_or_nan(st.b.valid, st.b.b) << ','
          << value_or_nan(st.b.valid, st.b.error) << ',' << st.b.events << '\n';
  }
  {
    // The rows of /ae_b_values, each with the words the reports print it with.
    paths.push_back(stem + "_ae_bvalue.csv");
    auto out = open_csv(paths.back());
    write_csv_header(out, b_value_columns());
    out << ",description\n";
    for (const auto& e : b_value_estimates(s)) {
      write_csv_row(out, b_value_row(e));
      out << ",\"" << b_line(e) << "\"\n";
    }
  }
  return paths;
}

}  // namespace fjdem
