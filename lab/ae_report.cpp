#include "lab/ae_report.hpp"

#include <cstdlib>
#include <filesystem>

#include "analysis/bvalue.hpp"
#include "analysis/fabric.hpp"
#include "io/run_tables.hpp"

namespace fjdem {

std::string ae_report(const std::string& run_file, double bin, int window) {
  const auto events = ae_events_from_columns(read_table(run_file, "ae_events"));
  auto number = [&](const char* key, double fallback) {
    const auto text = read_resolved_parameter(run_file, key);
    return text ? std::strtod(text->c_str(), nullptr) : fallback;
  };
  if (!(bin > 0)) bin = number("acoustic_emission.magnitude_bin", 0.1);
  if (window <= 0) window = static_cast<int>(number("acoustic_emission.window_events", 200));
  const AeStatistics s = analyse_catalogue(events, bin, window);
  namespace fs = std::filesystem;
  const fs::path path(run_file);
  const std::string stem = (path.parent_path() / path.stem()).string();
  std::string report = format_ae_statistics(s);
  if (has_table(run_file, "fabric")) {
    const int dimension = static_cast<int>(number("dimension", 2));
    report += "\n" + format_fabric_series(read_table(run_file, "fabric"), dimension);
  }
  report += "\nCSV:";
  for (const auto& p : write_ae_csv(s, events, stem)) report += " " + p;
  return report + "\n";
}

}  // namespace fjdem
