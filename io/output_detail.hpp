// What the sources of OutputFile share (io/output.cpp, output_datasets.cpp, output_tables.cpp,
// output_frames.cpp, output_specimen.cpp): its Impl and the appendable datasets it keeps. Private
// to io/; callers include io/output.hpp.
#pragma once
#include <cstdint>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "core/errors.hpp"
#include "io/hdf5.hpp"
#include "io/output.hpp"

namespace fjdem {
namespace detail {

// Fill values of the appendable datasets: what an entry extended but never written reads as.
inline const double kMissing = std::numeric_limits<double>::quiet_NaN();
inline const std::int64_t kMissingStep = -1;  // also the fill value of every integer dataset

inline const std::set<std::string> kReservedGroups = {"meta", "scene", "specimen", "frames"};

// A variable-length UTF-8 string type (invalid when HDF5 cannot make one).
Hid string_type();

inline bool valid_name(const std::string& name) {
  return !name.empty() && name != "." && name != ".." && name.find('/') == std::string::npos;
}

// An extendible dataset whose first dimension grows by appending entries.
struct Series {
  std::string name;             // full path, for messages
  Hid dataset;
  std::vector<hsize_t> record;  // shape of one entry: {} in 1D, {particles} or {particles, n}
  hsize_t size = 0;             // entries written
};

struct Table {
  std::vector<std::string> column_names;
  std::vector<Series> columns;
  std::vector<std::vector<double>> pending;  // per column, the rows not yet written
  std::uint64_t rows = 0;                    // written and pending
};

// Frames with a varying number of rows: the rows of all frames concatenated, one dataset per field.
struct FrameRows {
  std::vector<RowField> fields;
  std::vector<Series> series;
  Series offset, count;
  std::int64_t rows = 0;  // rows written, over all frames
};

}  // namespace detail

struct OutputFile::Impl {
  std::string path;
  Hid file;
  bool started = false;
  bool closed = false;
  bool specimen_written = false;
  std::map<std::string, detail::Table> tables;
  std::map<std::string, detail::FrameRows> frame_rows;

  bool frames_defined = false;
  std::size_t particles = 0;
  std::vector<FrameField> fields;
  std::vector<detail::Series> field_series;
  detail::Series step;
  detail::Series time;
  std::string created;  // /meta@time

  // Reopened to go on from a checkpoint (the append constructor): the declarations open the
  // groups and datasets that exist instead of creating them, and start() cuts every appendable
  // dataset back to its length at the checkpoint (append_sizes).
  bool appending = false;
  std::map<std::string, std::uint64_t> append_sizes;

  // Every appendable dataset; a new kind of appendable dataset must join here, so that
  // checkpoints count it and a restart cuts it back.
  template <class F>
  void for_each_series(F&& visit) {
    for (auto& entry : tables)
      for (auto& column : entry.second.columns) visit(column);
    for (auto& entry : frame_rows) {
      for (auto& field : entry.second.series) visit(field);
      visit(entry.second.offset);
      visit(entry.second.count);
    }
    for (auto& field : field_series) visit(field);
    if (frames_defined) {
      visit(step);
      visit(time);
    }
  }

  [[noreturn]] void fail(const std::string& what) const {
    throw RuntimeError("output file \"" + path + "\": cannot " + what + ": " + hdf5_message());
  }
  [[noreturn]] void misuse(const std::string& what) const {
    throw RuntimeError("output file \"" + path + "\": " + what);
  }
  template <class T>
  T check(T status, const std::string& what) const {
    if (status < 0) fail(what);
    return status;
  }

  void require_open(const std::string& action) const {
    if (closed) misuse("cannot " + action + ": the file is closed");
  }
  void require_declaring(const std::string& action) const {
    require_open(action);
    if (started) {
      misuse("cannot " + action +
             " after start(): in SWMR mode only appends to declared datasets are possible");
    }
  }
  void require_started(const std::string& action) const {
    require_open(action);
    if (!started) misuse("cannot " + action + " before start()");
  }

  // Creating and writing datasets (io/output_datasets.cpp). When appending, the create_ calls
  // open what exists and the write_ calls of attributes do nothing.
  Hid create_group(hid_t parent, const std::string& name, const std::string& full);
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       hid_t file_type, hid_t memory_type, const void* value);
  void write_attribute(hid_t object, const std::string& object_name, const char* name, double v);
  void write_attribute(hid_t object, const std::string& object_name, const char* name, int v);
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       std::uint64_t v);
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       const std::string& v);
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       const std::vector<std::string>& v);
  void write_doubles(hid_t parent, const std::string& name, const std::string& full,
                     const std::vector<hsize_t>& dims, const std::vector<double>& values);
  void write_string(hid_t parent, const std::string& name, const std::string& full,
                    const std::string& value, const std::string& file_attribute);
  void write_strings(hid_t parent, const std::string& name, const std::string& full,
                     const std::vector<std::string>& values);
  detail::Series create_series(hid_t parent, const std::string& name, const std::string& full,
                               hid_t file_type, hid_t fill_type, const void* fill,
                               const std::vector<hsize_t>& record, hsize_t chunk_entries, bool compress);
  detail::Series open_series(hid_t parent, const std::string& name, const std::string& full,
                             const std::vector<hsize_t>& record);
  void append(detail::Series& series, hsize_t count, hid_t memory_type, const void* data);

  // The file as a whole (io/output.cpp).
  void cut_back_to_checkpoint();
  void flush();
};

}  // namespace fjdem
