// CSV export of a run's tables and the report driver (io/export.hpp).
#include "io/export.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "core/errors.hpp"
#include "io/hdf5.hpp"
#include "io/text.hpp"

#include <fjdem_report_script.hpp>  // FJDEM_REPORT_SCRIPT, written by CMakeLists.txt

namespace fjdem {
namespace {

namespace fs = std::filesystem;

// A metadata read that fails its checksum is retried this often (as in io/output_specimen.cpp): enough
// for a live writer, short on a file whose writer was killed mid-write.
constexpr unsigned kSwmrReadAttempts = 20;

struct Table {
  std::string name;
  std::vector<std::string> columns;
  std::vector<std::vector<double>> values;  // per column
};

InputError error(const std::string& path, const std::string& what) {
  return InputError("\"" + path + "\": " + what);
}

// The `columns` attribute of a group (1D, variable-length strings); empty when it has none.
std::vector<std::string> column_names(hid_t group) {
  if (H5Aexists(group, "columns") <= 0) return {};
  Hid attribute(H5Aopen(group, "columns", H5P_DEFAULT), H5Aclose);
  Hid space(H5Aget_space(attribute.get()), H5Sclose);
  Hid type(H5Aget_type(attribute.get()), H5Tclose);
  if (attribute.get() < 0 || space.get() < 0 || type.get() < 0 || H5Tget_class(type.get()) != H5T_STRING ||
      H5Tis_variable_str(type.get()) <= 0 || H5Sget_simple_extent_ndims(space.get()) != 1) {
    return {};
  }
  const auto n = static_cast<std::size_t>(H5Sget_simple_extent_npoints(space.get()));
  std::vector<char*> texts(n, nullptr);
  Hid memory(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(memory.get(), H5T_VARIABLE);
  H5Tset_cset(memory.get(), H5T_CSET_UTF8);
  std::vector<std::string> names;
  if (n > 0 && H5Aread(attribute.get(), memory.get(), texts.data()) >= 0) {
    for (char* t : texts) names.push_back(t != nullptr ? t : "");
    H5Dvlen_reclaim(memory.get(), space.get(), H5P_DEFAULT, texts.data());
  }
  return names;
}

std::vector<double> read_column(const std::string& path, hid_t group, const std::string& table,
                                const std::string& column) {
  const std::string full = "/" + table + "/" + column;
  if (H5Lexists(group, column.c_str(), H5P_DEFAULT) <= 0) throw error(path, "table column " + full + " is missing");
  Hid dataset(H5Dopen2(group, column.c_str(), H5P_DEFAULT), H5Dclose);
  Hid space(H5Dget_space(dataset.get()), H5Sclose);
  if (dataset.get() < 0 || space.get() < 0 || H5Sget_simple_extent_ndims(space.get()) != 1) {
    throw error(path, full + " is not a 1D dataset");
  }
  hsize_t rows = 0;
  H5Sget_simple_extent_dims(space.get(), &rows, nullptr);
  std::vector<double> values(rows);
  if (rows > 0 && H5Dread(dataset.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) < 0) {
    throw error(path, "cannot read " + full);
  }
  return values;
}

// Opens read-only; a file whose writer is running or was killed opens only as a SWMR reader.
hid_t open_run(const std::string& path, bool& complete) {
  complete = true;
  hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file >= 0) return file;
  complete = false;
  Hid access(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  H5Pset_metadata_read_attempts(access.get(), kSwmrReadAttempts);
  return H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, access.get());
}

std::vector<Table> read_tables(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  std::error_code ec;
  if (const std::string problem = not_a_regular_file(path); !problem.empty()) throw error(path, problem);
  bool complete = true;
  Hid file(open_run(path, complete), H5Fclose);
  if (file.get() < 0) throw error(path, "not a readable HDF5 file");
  std::vector<std::string> groups;
  H5Literate(
      file.get(), H5_INDEX_NAME, H5_ITER_INC, nullptr,
      [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
        static_cast<std::vector<std::string>*>(data)->push_back(name);
        return 0;
      },
      &groups);
  std::vector<Table> tables;
  for (const auto& name : groups) {
    Hid group(H5Oopen(file.get(), name.c_str(), H5P_DEFAULT), H5Oclose);
    if (group.get() < 0 || H5Iget_type(group.get()) != H5I_GROUP) continue;
    Table t;
    t.name = name;
    t.columns = column_names(group.get());
    if (t.columns.empty()) continue;  // not a table (meta, scene, frames...)
    for (const auto& column : t.columns) t.values.push_back(read_column(path, group.get(), name, column));
    // The complete rows (docs/output.md, After a kill): as many as the shortest column holds, and
    // in a file whose writer did not close it, less trailing rows that hold the fill value NaN.
    std::size_t rows = t.values.front().size();
    for (const auto& v : t.values) rows = std::min(rows, v.size());
    auto has_nan = [&](std::size_t r) {
      return std::any_of(t.values.begin(), t.values.end(), [&](const auto& v) { return std::isnan(v[r]); });
    };
    while (!complete && rows > 0 && has_nan(rows - 1)) --rows;
    for (auto& v : t.values) v.resize(rows);
    tables.push_back(std::move(t));
  }
  return tables;
}

// Shortest text that reads back as the same double.
std::string text(double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  return std::string(buffer, result.ptr);
}

std::string csv_field(const std::string& name) {
  if (name.find_first_of(",\"\n") == std::string::npos) return name;
  std::string quoted = "\"";
  for (char c : name) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

void write_csv(const std::string& path, const Table& t) {
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::trunc);
    if (!out) throw InputError("cannot write \"" + temporary + "\"");
    for (std::size_t c = 0; c < t.columns.size(); ++c) out << (c ? "," : "") << csv_field(t.columns[c]);
    out << '\n';
    const std::size_t rows = t.values.empty() ? 0 : t.values.front().size();
    for (std::size_t r = 0; r < rows; ++r) {
      for (std::size_t c = 0; c < t.values.size(); ++c) out << (c ? "," : "") << text(t.values[c][r]);
      out << '\n';
    }
    out.close();
    if (!out) throw RuntimeError("cannot write \"" + temporary + "\" (disk full?)");
  }
  std::error_code ec;
  fs::rename(temporary, path, ec);
  if (ec) throw RuntimeError("cannot rename \"" + temporary + "\" to \"" + path + "\": " + ec.message());
}

// RUN.h5 -> RUN<suffix>, beside it.
std::string beside(const std::string& h5_path, const std::string& suffix) {
  const fs::path p(h5_path);
  return (p.parent_path() / (p.stem().string() + suffix)).string();
}

}  // namespace

std::vector<std::string> export_tables(const std::string& h5_path) {
  std::vector<std::string> written;
  for (const Table& t : read_tables(h5_path)) {
    const std::string csv = beside(h5_path, "_" + t.name + ".csv");
    write_csv(csv, t);
    written.push_back(csv);
  }
  return written;
}

std::string report_folder(const std::string& h5_path) { return beside(h5_path, "_report"); }

int run_report(const std::string& h5_path) {
  std::error_code ec;
  if (const std::string problem = not_a_regular_file(h5_path); !problem.empty())
    throw InputError("\"" + h5_path + "\": " + problem);
  const char* python_env = std::getenv("FJDEM_PYTHON");
  const char* script_env = std::getenv("FJDEM_REPORT_SCRIPT");
  const std::string python = python_env != nullptr && *python_env ? python_env : "/usr/bin/python3";
  const std::string script = script_env != nullptr && *script_env ? script_env : FJDEM_REPORT_SCRIPT;
  if (access(python.c_str(), X_OK) != 0) {
    throw InputError("the report needs " + python +
                     " with h5py and matplotlib (Debian: apt-get install python3-h5py python3-matplotlib; "
                     "scripts/setup.sh installs them), or FJDEM_PYTHON set to such an interpreter");
  }
  if (!fs::is_regular_file(script, ec)) {
    throw InputError("report script \"" + script + "\" not found (set FJDEM_REPORT_SCRIPT)");
  }
  const std::string folder = report_folder(h5_path);
  const pid_t child = fork();
  if (child < 0) throw RuntimeError("cannot start " + python);
  if (child == 0) {
    std::vector<char*> argv = {const_cast<char*>(python.c_str()), const_cast<char*>(script.c_str()),
                               const_cast<char*>(h5_path.c_str()), const_cast<char*>("--output"),
                               const_cast<char*>(folder.c_str()), nullptr};
    execv(python.c_str(), argv.data());
    _exit(127);
  }
  int status = 0;
  while (waitpid(child, &status, 0) < 0) {
    if (errno != EINTR) throw RuntimeError("lost the report process");
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

}  // namespace fjdem
