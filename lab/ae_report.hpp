// The acoustic-emission report of a finished run (`fjdem ae`).
#pragma once
#include <string>

namespace fjdem {

// `fjdem ae RUN.h5`: reads the catalogue, writes the CSV files next to the run, returns the report.
// bin <= 0 and window <= 0 take the run's acoustic_emission.magnitude_bin and window_events.
std::string ae_report(const std::string& run_file, double bin, int window);

}  // namespace fjdem
