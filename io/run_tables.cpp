#include "io/run_tables.hpp"

#include <algorithm>
#include <filesystem>
#include <limits>

#include "core/errors.hpp"
#include "io/hdf5.hpp"
#include "io/text.hpp"

namespace fjdem {

namespace {


// Opens a closed file read-only, and a file whose writer runs (or was killed) as SWMR reader.
hid_t open_for_reading(const std::string& path) {
  silence_hdf5_errors();
  std::error_code ec;
  if (const std::string problem = not_a_regular_file(path); !problem.empty()) throw InputError(path + ": " + problem);
  hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) file = H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, H5P_DEFAULT);
  if (file < 0) throw InputError(path + ": not a readable HDF5 file");
  return file;
}

std::vector<std::string> read_strings(hid_t object, bool attribute) {
  Hid space(attribute ? H5Aget_space(object) : H5Dget_space(object), H5Sclose);
  const hssize_t n = space.valid() ? H5Sget_simple_extent_npoints(space.get()) : -1;
  if (n < 0) return {};
  Hid type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  std::vector<char*> raw(static_cast<size_t>(n), nullptr);
  const herr_t status = n == 0 ? 0
                        : attribute ? H5Aread(object, type.get(), raw.data())
                                    : H5Dread(object, type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, raw.data());
  std::vector<std::string> out;
  for (char* s : raw) {
    out.push_back(status >= 0 && s != nullptr ? s : "");
    if (s != nullptr) H5free_memory(s);
  }
  return out;
}

std::vector<double> read_doubles(hid_t group, const std::string& name) {
  Hid set(H5Dopen2(group, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!set.valid()) return {};
  Hid space(H5Dget_space(set.get()), H5Sclose);
  hsize_t n = 0;
  if (H5Sget_simple_extent_ndims(space.get()) != 1) return {};
  H5Sget_simple_extent_dims(space.get(), &n, nullptr);
  std::vector<double> values(n);
  if (n > 0 && H5Dread(set.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) < 0) return {};
  return values;
}

}  // namespace

std::map<std::string, std::vector<double>> read_table(const std::string& path, const std::string& table) {
  Hid file(open_for_reading(path), H5Fclose);
  if (H5Lexists(file.get(), table.c_str(), H5P_DEFAULT) <= 0)
    throw InputError(path + ": no table /" + table + " (was the run made with it enabled?)");
  Hid group(H5Gopen2(file.get(), table.c_str(), H5P_DEFAULT), H5Gclose);
  if (!group.valid() || H5Aexists(group.get(), "columns") <= 0) throw InputError(path + ": /" + table + " is not a table");
  Hid attribute(H5Aopen(group.get(), "columns", H5P_DEFAULT), H5Aclose);
  std::map<std::string, std::vector<double>> columns;
  size_t rows = std::numeric_limits<size_t>::max();
  for (const auto& name : read_strings(attribute.get(), true)) {
    columns[name] = read_doubles(group.get(), name);
    rows = std::min(rows, columns[name].size());
  }
  // A killed run may leave columns of different lengths; only whole rows count.
  for (auto& [name, values] : columns) values.resize(rows);
  return columns;
}

bool has_table(const std::string& path, const std::string& table) {
  Hid file(open_for_reading(path), H5Fclose);
  return H5Lexists(file.get(), table.c_str(), H5P_DEFAULT) > 0;
}

std::optional<std::string> read_resolved_parameter(const std::string& path, const std::string& key) {
  Hid file(open_for_reading(path), H5Fclose);
  if (H5Lexists(file.get(), "scene", H5P_DEFAULT) <= 0 || H5Lexists(file.get(), "scene/resolved", H5P_DEFAULT) <= 0)
    return std::nullopt;
  Hid keys(H5Dopen2(file.get(), "scene/resolved/keys", H5P_DEFAULT), H5Dclose);
  Hid values(H5Dopen2(file.get(), "scene/resolved/values", H5P_DEFAULT), H5Dclose);
  if (!keys.valid() || !values.valid()) return std::nullopt;
  const auto k = read_strings(keys.get(), false), v = read_strings(values.get(), false);
  for (size_t i = 0; i < k.size() && i < v.size(); ++i)
    if (k[i] == key) return v[i];
  return std::nullopt;
}

}  // namespace fjdem
