// Reading a run's HDF5 file back: its tables column by column and its resolved scene
// parameters (docs/output.md). What `fjdem ae`, `fjdem calibrate` and the tests read.
#pragma once
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace fjdem {

// A table of an output file, column by column (rows a killed run left unwritten are dropped).
// Throws InputError naming the file when it or the table is missing.
std::map<std::string, std::vector<double>> read_table(const std::string& path, const std::string& table);
bool has_table(const std::string& path, const std::string& table);  // is /table in the run file?
// A resolved scene parameter of an output file (/scene/resolved), as text; empty when absent.
std::optional<std::string> read_resolved_parameter(const std::string& path, const std::string& key);

}  // namespace fjdem
