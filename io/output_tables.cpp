// The tables of the output file (/<table>/<column>, docs/output.md): rows buffered until a flush,
// the row counts and columns asked back, a column rewritten at the end of a run.
#include <algorithm>
#include <set>
#include <string>
#include <vector>

#include "io/hdf5.hpp"
#include "io/output.hpp"
#include "io/output_detail.hpp"

namespace fjdem {

using detail::kMissing;
using detail::kReservedGroups;
using detail::Series;
using detail::Table;
using detail::valid_name;

namespace {

// Rows per chunk of a table column: 8 KiB chunks, and few enough of them that the chunk index
// stays small for long runs.
constexpr hsize_t kRowsPerChunk = 1024;

std::string join(const std::vector<std::string>& names) {
  std::string text;
  for (const auto& name : names) text += (text.empty() ? "" : ", ") + name;
  return text.empty() ? std::string("none") : text;
}

}  // namespace

void OutputFile::define_table(const std::string& table, const std::vector<std::string>& columns) {
  Impl& m = *impl_;
  m.require_declaring("define table \"" + table + "\"");
  if (!valid_name(table)) m.misuse("table name \"" + table + "\" is empty or holds a '/'");
  if (kReservedGroups.count(table) != 0 || m.frame_rows.count(table) != 0) {
    m.misuse("table name \"" + table + "\" is taken by /" + table);
  }
  if (m.tables.count(table) != 0) m.misuse("table \"" + table + "\" is already defined");
  if (columns.empty()) m.misuse("table \"" + table + "\" has no columns");
  std::set<std::string> seen;
  for (const auto& column : columns) {
    if (!valid_name(column)) {
      m.misuse("column name \"" + column + "\" of table \"" + table + "\" is empty or holds a '/'");
    }
    if (!seen.insert(column).second) {
      m.misuse("column \"" + column + "\" appears twice in table \"" + table + "\"");
    }
  }
  Table t;
  t.column_names = columns;
  Hid group = m.create_group(m.file.get(), table, "/" + table);
  m.write_attribute(group.get(), "/" + table, "columns", columns);
  for (const auto& column : columns) {
    t.columns.push_back(m.create_series(group.get(), column, "/" + table + "/" + column,
                                        H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &kMissing, {},
                                        kRowsPerChunk, false));
  }
  t.pending.resize(columns.size());
  m.tables.emplace(table, std::move(t));
}

void OutputFile::append_row(const std::string& table, const std::vector<double>& row) {
  Impl& m = *impl_;
  m.require_started("append a row");
  auto it = m.tables.find(table);
  if (it == m.tables.end()) {
    std::vector<std::string> names;
    for (const auto& entry : m.tables) names.push_back(entry.first);
    m.misuse("no table \"" + table + "\" (defined: " + join(names) + ")");
  }
  Table& t = it->second;
  if (row.size() != t.columns.size()) {
    m.misuse("a row of " + std::to_string(row.size()) + " values for table \"" + table +
             "\" of " + std::to_string(t.columns.size()) + " columns (" + join(t.column_names) +
             ")");
  }
  for (std::size_t c = 0; c < row.size(); ++c) t.pending[c].push_back(row[c]);
  ++t.rows;
}

std::uint64_t OutputFile::rows(const std::string& table) const {
  auto it = impl_->tables.find(table);
  return it == impl_->tables.end() ? 0 : it->second.rows;
}

std::vector<std::string> OutputFile::columns(const std::string& table) const {
  auto it = impl_->tables.find(table);
  return it == impl_->tables.end() ? std::vector<std::string>{} : it->second.column_names;
}

void OutputFile::overwrite_column(const std::string& table, const std::string& column,
                                  const std::vector<double>& values) {
  Impl& m = *impl_;
  m.require_started("overwrite a column");
  auto it = m.tables.find(table);
  if (it == m.tables.end()) m.misuse("no table \"" + table + "\" to overwrite a column of");
  Table& t = it->second;
  const auto at = std::find(t.column_names.begin(), t.column_names.end(), column);
  if (at == t.column_names.end()) m.misuse("table \"" + table + "\" has no column \"" + column + "\"");
  m.flush();
  Series& series = t.columns[static_cast<std::size_t>(at - t.column_names.begin())];
  const hsize_t count = values.size();
  if (count > series.size) {
    m.misuse("cannot overwrite " + std::to_string(count) + " rows of " + series.name + ", which has " +
             std::to_string(series.size));
  }
  if (count == 0) return;
  const std::string what = "overwrite dataset " + series.name;
  const hsize_t start = 0;
  Hid file_space(m.check(H5Dget_space(series.dataset.get()), what), H5Sclose);
  m.check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, &start, nullptr, &count, nullptr), what);
  Hid memory_space(m.check(H5Screate_simple(1, &count, nullptr), what), H5Sclose);
  m.check(H5Dwrite(series.dataset.get(), H5T_NATIVE_DOUBLE, memory_space.get(), file_space.get(), H5P_DEFAULT,
                   values.data()),
          what);
  m.check(H5Fflush(m.file.get(), H5F_SCOPE_GLOBAL), "flush the file");
}

}  // namespace fjdem
