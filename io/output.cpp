// HDF5 output of a run, written in single-writer/multiple-reader (SWMR) mode. The layout and the
// reasons for SWMR are in docs/output.md.
#include "io/output.hpp"

#include <unistd.h>

#include <algorithm>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <limits>
#include <map>
#include <set>

#include "core/errors.hpp"
#include "io/hdf5.hpp"

namespace fjdem {
namespace {

// Rows per chunk of a table column: 8 KiB chunks, and few enough of them that the chunk index
// stays small for long runs.
constexpr hsize_t kRowsPerChunk = 1024;
// Entries per chunk of /frames/step and /frames/time.
constexpr hsize_t kFramesPerChunk = 64;
// Rows per chunk of a frame-rows field (joint_frames): a frame of a few thousand joints fills
// about one chunk, which deflate then compresses well.
constexpr hsize_t kFrameRowsPerChunk = 4096;
// Metadata is allocated in pages of this size, so that no piece of it straddles a page of the
// operating system: a write() cut short by SIGKILL stops at such a page boundary, and a piece
// of metadata cut in two would fail its checksum for every later reader (docs/output.md).
constexpr hsize_t kFilePageBytes = 4096;
// HDF5 refuses chunks of 4 GiB or more.
constexpr hsize_t kMaxChunkBytes = 0xFFFFFFFFull;

// Fill values of the appendable datasets: what an entry extended but never written reads as.
const double kMissing = std::numeric_limits<double>::quiet_NaN();
const std::int64_t kMissingStep = -1;  // also the fill value of every integer dataset

// A SWMR reader retries a piece of metadata whose checksum fails, doubling a nanosecond sleep
// each time; HDF5's default of 100 attempts would wait for ever on a file whose writer died
// mid-write. 20 attempts wait a few milliseconds in all, plenty for a live writer.
constexpr unsigned kSwmrReadAttempts = 20;

const std::set<std::string> kReservedGroups = {"meta", "scene", "specimen", "frames"};


Hid string_type() {
  Hid type(H5Tcopy(H5T_C_S1), H5Tclose);
  if (type.valid()) {
    H5Tset_size(type.get(), H5T_VARIABLE);
    H5Tset_cset(type.get(), H5T_CSET_UTF8);
  }
  return type;
}

std::string iso_time_now() {
  std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

std::string join(const std::vector<std::string>& names) {
  std::string text;
  for (const auto& name : names) text += (text.empty() ? "" : ", ") + name;
  return text.empty() ? std::string("none") : text;
}

bool valid_name(const std::string& name) {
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

}  // namespace

struct OutputFile::Impl {
  std::string path;
  Hid file;
  bool started = false;
  bool closed = false;
  bool specimen_written = false;
  std::map<std::string, Table> tables;
  std::map<std::string, FrameRows> frame_rows;

  bool frames_defined = false;
  std::size_t particles = 0;
  std::vector<FrameField> fields;
  std::vector<Series> field_series;
  Series step;
  Series time;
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

  Hid create_group(hid_t parent, const std::string& name, const std::string& full) {
    if (appending) return Hid(check(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), "open group " + full), H5Gclose);
    return Hid(check(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                     "create group " + full),
               H5Gclose);
  }

  // Writes a scalar attribute of a fixed-size type.
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       hid_t file_type, hid_t memory_type, const void* value) {
    if (appending) return;  // written when the file was created
    const std::string what = "write attribute " + object_name + "@" + name;
    Hid space(check(H5Screate(H5S_SCALAR), what), H5Sclose);
    Hid attribute(check(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                        what),
                  H5Aclose);
    check(H5Awrite(attribute.get(), memory_type, value), what);
  }
  void write_attribute(hid_t object, const std::string& object_name, const char* name, double v) {
    write_attribute(object, object_name, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &v);
  }
  void write_attribute(hid_t object, const std::string& object_name, const char* name, int v) {
    write_attribute(object, object_name, name, H5T_STD_I32LE, H5T_NATIVE_INT, &v);
  }
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       std::uint64_t v) {
    write_attribute(object, object_name, name, H5T_STD_U64LE, H5T_NATIVE_UINT64, &v);
  }
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       const std::string& v) {
    Hid type = string_type();
    check(type.get(), "make a string type");
    const char* text = v.c_str();
    write_attribute(object, object_name, name, type.get(), type.get(), &text);
  }
  // A 1D attribute of variable-length strings.
  void write_attribute(hid_t object, const std::string& object_name, const char* name,
                       const std::vector<std::string>& v) {
    if (appending) return;
    const std::string what = "write attribute " + object_name + "@" + name;
    Hid type = string_type();
    check(type.get(), "make a string type");
    const hsize_t n = v.size();
    Hid space(check(H5Screate_simple(1, &n, nullptr), what), H5Sclose);
    Hid attribute(check(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                        what),
                  H5Aclose);
    std::vector<const char*> texts;
    for (const auto& s : v) texts.push_back(s.c_str());
    if (n > 0) check(H5Awrite(attribute.get(), type.get(), texts.data()), what);
  }

  // A fixed-size dataset of doubles, contiguous.
  void write_doubles(hid_t parent, const std::string& name, const std::string& full,
                     const std::vector<hsize_t>& dims, const std::vector<double>& values) {
    const std::string what = "write dataset " + full;
    Hid space(check(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), what),
              H5Sclose);
    Hid dataset(check(H5Dcreate2(parent, name.c_str(), H5T_IEEE_F64LE, space.get(), H5P_DEFAULT,
                                 H5P_DEFAULT, H5P_DEFAULT),
                      what),
                H5Dclose);
    if (!values.empty()) {
      check(H5Dwrite(dataset.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT,
                     values.data()),
            what);
    }
  }

  // A scalar string dataset.
  void write_string(hid_t parent, const std::string& name, const std::string& full,
                    const std::string& value, const std::string& file_attribute) {
    const std::string what = "write dataset " + full;
    Hid type = string_type();
    check(type.get(), "make a string type");
    Hid space(check(H5Screate(H5S_SCALAR), what), H5Sclose);
    Hid dataset(check(H5Dcreate2(parent, name.c_str(), type.get(), space.get(), H5P_DEFAULT,
                                 H5P_DEFAULT, H5P_DEFAULT),
                      what),
                H5Dclose);
    const char* text = value.c_str();
    check(H5Dwrite(dataset.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, &text), what);
    write_attribute(dataset.get(), full, "file", file_attribute);
  }

  // A 1D dataset of strings (possibly empty).
  void write_strings(hid_t parent, const std::string& name, const std::string& full,
                     const std::vector<std::string>& values) {
    const std::string what = "write dataset " + full;
    Hid type = string_type();
    check(type.get(), "make a string type");
    const hsize_t n = values.size();
    Hid space(check(H5Screate_simple(1, &n, nullptr), what), H5Sclose);
    Hid dataset(check(H5Dcreate2(parent, name.c_str(), type.get(), space.get(), H5P_DEFAULT,
                                 H5P_DEFAULT, H5P_DEFAULT),
                      what),
                H5Dclose);
    std::vector<const char*> texts;
    for (const auto& s : values) texts.push_back(s.c_str());
    if (n > 0) {
      check(H5Dwrite(dataset.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, texts.data()),
            what);
    }
  }

  // An empty dataset of shape (0, record...) that grows along its first dimension.
  // Entries that a killed run had extended but not yet written read as `fill` (NaN, or -1 for
  // steps), so that a reader can tell them from data (docs/output.md, After a kill).
  Series create_series(hid_t parent, const std::string& name, const std::string& full,
                       hid_t file_type, hid_t fill_type, const void* fill,
                       const std::vector<hsize_t>& record, hsize_t chunk_entries, bool compress) {
    if (appending) return open_series(parent, name, full, record);
    const std::string what = "create dataset " + full;
    std::vector<hsize_t> dims{0}, max_dims{H5S_UNLIMITED}, chunk{chunk_entries};
    for (hsize_t d : record) {
      dims.push_back(d);
      max_dims.push_back(d);
      chunk.push_back(d);
    }
    const int rank = static_cast<int>(dims.size());
    Hid space(check(H5Screate_simple(rank, dims.data(), max_dims.data()), what), H5Sclose);
    Hid properties(check(H5Pcreate(H5P_DATASET_CREATE), what), H5Pclose);
    check(H5Pset_chunk(properties.get(), rank, chunk.data()), what);
    check(H5Pset_fill_value(properties.get(), fill_type, fill), what);
    if (compress && H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) {
      unsigned config = 0;
      if (H5Zget_filter_info(H5Z_FILTER_DEFLATE, &config) >= 0 &&
          (config & H5Z_FILTER_CONFIG_ENCODE_ENABLED) != 0) {
        // Shuffling the bytes of doubles first roughly doubles what deflate gains on them.
        check(H5Pset_shuffle(properties.get()), what);
        check(H5Pset_deflate(properties.get(), 1), what);
      }
    }
    Series series;
    series.name = full;
    series.record = record;
    series.dataset = Hid(check(H5Dcreate2(parent, name.c_str(), file_type, space.get(),
                                          H5P_DEFAULT, properties.get(), H5P_DEFAULT),
                               what),
                         H5Dclose);
    return series;
  }

  // An appendable dataset of the file being continued; its shape must be (entries, record...).
  Series open_series(hid_t parent, const std::string& name, const std::string& full,
                     const std::vector<hsize_t>& record) {
    Series series;
    series.name = full;
    series.record = record;
    series.dataset = Hid(check(H5Dopen2(parent, name.c_str(), H5P_DEFAULT), "open dataset " + full), H5Dclose);
    Hid space(check(H5Dget_space(series.dataset.get()), "open dataset " + full), H5Sclose);
    std::vector<hsize_t> dims(record.size() + 1);
    if (H5Sget_simple_extent_ndims(space.get()) != static_cast<int>(dims.size()))
      misuse(full + " does not have the rank this run writes");
    H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
    if (!std::equal(record.begin(), record.end(), dims.begin() + 1))
      misuse(full + " does not have the shape per entry that this run writes (another specimen?)");
    series.size = dims[0];
    return series;
  }

  // At a restart: every appendable dataset back to its length at the checkpoint.
  void cut_back_to_checkpoint() {
    std::size_t matched = 0;
    for_each_series([&](Series& series) {
      auto it = append_sizes.find(series.name);
      if (it == append_sizes.end()) misuse(series.name + " is not in the checkpoint (written by another scene?)");
      ++matched;
      const hsize_t keep = it->second;
      if (series.size < keep) {
        misuse(series.name + " has " + std::to_string(series.size) + " entries, fewer than the " +
               std::to_string(keep) + " counted at the checkpoint: not the output this checkpoint belongs to");
      }
      std::vector<hsize_t> dims{keep};
      dims.insert(dims.end(), series.record.begin(), series.record.end());
      check(H5Dset_extent(series.dataset.get(), dims.data()), "cut back dataset " + series.name);
      series.size = keep;
    });
    if (matched != append_sizes.size()) misuse("the checkpoint counts datasets that this run does not write");
    for (auto& entry : tables) entry.second.rows = entry.second.columns.front().size;
    for (auto& entry : frame_rows) entry.second.rows = static_cast<std::int64_t>(entry.second.series.front().size);
  }

  // Extends the dataset by `count` entries and writes them (row-major, `memory_type`).
  void append(Series& series, hsize_t count, hid_t memory_type, const void* data) {
    const std::string what = "append to dataset " + series.name;
    std::vector<hsize_t> new_dims{series.size + count}, start{series.size}, block{count};
    for (hsize_t d : series.record) {
      new_dims.push_back(d);
      start.push_back(0);
      block.push_back(d);
    }
    const int rank = static_cast<int>(new_dims.size());
    check(H5Dset_extent(series.dataset.get(), new_dims.data()), what);
    Hid file_space(check(H5Dget_space(series.dataset.get()), what), H5Sclose);
    check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr,
                              block.data(), nullptr),
          what);
    Hid memory_space(check(H5Screate_simple(rank, block.data(), nullptr), what), H5Sclose);
    check(H5Dwrite(series.dataset.get(), memory_type, memory_space.get(), file_space.get(),
                   H5P_DEFAULT, data),
          what);
    series.size += count;
  }

  void flush() {
    for (auto& [name, table] : tables) {
      const std::size_t rows = table.pending.front().size();
      if (rows == 0) continue;
      for (std::size_t c = 0; c < table.columns.size(); ++c) {
        append(table.columns[c], rows, H5T_NATIVE_DOUBLE, table.pending[c].data());
        table.pending[c].clear();
      }
    }
    check(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), "flush the file");
  }
};

OutputFile::OutputFile(const std::string& path, const Scene& scene, const RunInfo& info)
    : impl_(std::make_unique<Impl>()) {
  namespace fs = std::filesystem;
  silence_hdf5_errors();
  impl_->path = path;
  const std::string key = "output.file = \"" + path + "\": ";
  if (path.empty()) throw InputError("output.file: the file name is empty");
  fs::path folder = fs::path(path).parent_path();
  if (folder.empty()) folder = ".";
  std::error_code error;
  if (!fs::is_directory(folder, error)) {
    throw InputError(key + "the folder \"" + folder.string() + "\" does not exist");
  }
  if (access(folder.c_str(), W_OK | X_OK) != 0) {
    throw InputError(key + "the folder \"" + folder.string() + "\" is not writable");
  }

  // The latest file format is what SWMR needs (version-2 object headers, chunk indexes).
  Hid access_list(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (!access_list.valid() ||
      H5Pset_libver_bounds(access_list.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST) < 0) {
    impl_->fail("set up the file access properties");
  }
  Hid creation_list(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  if (!creation_list.valid() ||
      H5Pset_file_space_strategy(creation_list.get(), H5F_FSPACE_STRATEGY_PAGE, 0, 1) < 0 ||
      H5Pset_file_space_page_size(creation_list.get(), kFilePageBytes) < 0) {
    impl_->fail("set up the file creation properties");
  }
  impl_->file = Hid(
      H5Fcreate(path.c_str(), H5F_ACC_TRUNC, creation_list.get(), access_list.get()), H5Fclose);
  if (!impl_->file.valid()) throw InputError(key + "cannot create the file: " + hdf5_message());
  const hid_t file = impl_->file.get();

  Hid meta = impl_->create_group(file, "meta", "/meta");
  impl_->write_attribute(meta.get(), "/meta", "version", info.version);
  impl_->write_attribute(meta.get(), "/meta", "dimension", scene.dimension);
  impl_->write_attribute(meta.get(), "/meta", "backend", info.backend);
  impl_->write_attribute(meta.get(), "/meta", "threads", info.threads);
  impl_->write_attribute(meta.get(), "/meta", "seed", scene.seed);
  impl_->created = iso_time_now();
  impl_->write_attribute(meta.get(), "/meta", "time", impl_->created);
  impl_->write_attribute(meta.get(), "/meta", "title", scene.title);

  Hid scene_group = impl_->create_group(file, "scene", "/scene");
  impl_->write_string(scene_group.get(), "source", "/scene/source", scene.source_text,
                      scene.source_name);
  impl_->write_strings(scene_group.get(), "overrides", "/scene/overrides", scene.overrides);
  Hid resolved = impl_->create_group(scene_group.get(), "resolved", "/scene/resolved");
  std::vector<std::string> keys, values;
  for (const auto& [k, v] : resolved_parameters(scene)) {
    keys.push_back(k);
    values.push_back(v);
  }
  impl_->write_strings(resolved.get(), "keys", "/scene/resolved/keys", keys);
  impl_->write_strings(resolved.get(), "values", "/scene/resolved/values", values);
}

OutputFile::OutputFile(const std::string& path, const std::map<std::string, std::uint64_t>& sizes)
    : impl_(std::make_unique<Impl>()) {
  silence_hdf5_errors();
  Impl& m = *impl_;
  m.path = path;
  m.appending = true;
  m.append_sizes = sizes;
  const std::string key = "output file \"" + path + "\": ";
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error))
    throw InputError(key + "no such file: a restart goes on appending to the output its checkpoint was taken with");
  Hid access_list(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (!access_list.valid() ||
      H5Pset_libver_bounds(access_list.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST) < 0) {
    m.fail("set up the file access properties");
  }
  // A run that was killed leaves the file marked as open by its SWMR writer; HDF5 clears the mark
  // only through this property of its file access lists, which its own h5clear sets.
  hbool_t clear = true;
  if (H5Pexist(access_list.get(), "clear_status_flags") > 0) H5Pset(access_list.get(), "clear_status_flags", &clear);
  m.file = Hid(H5Fopen(path.c_str(), H5F_ACC_RDWR, access_list.get()), H5Fclose);
  if (!m.file.valid()) throw InputError(key + "cannot open it to append: " + hdf5_message());
  Hid meta(H5Gopen2(m.file.get(), "meta", H5P_DEFAULT), H5Gclose);
  Hid attribute(meta.valid() ? H5Aopen(meta.get(), "time", H5P_DEFAULT) : -1, H5Aclose);
  Hid type = string_type();
  char* text = nullptr;
  if (!attribute.valid() || H5Aread(attribute.get(), type.get(), &text) < 0)
    throw InputError(key + "no /meta@time: not an fjdem output file");
  m.created = text ? text : "";
  if (text) H5free_memory(text);
}

std::map<std::string, std::uint64_t> OutputFile::dataset_sizes() {
  Impl& m = *impl_;
  m.require_started("count the datasets");
  m.flush();
  std::map<std::string, std::uint64_t> sizes;
  m.for_each_series([&](Series& series) { sizes[series.name] = series.size; });
  return sizes;
}

const std::string& OutputFile::created() const { return impl_->created; }

OutputFile::~OutputFile() {
  try {
    close();
  } catch (const std::exception& e) {
    std::cerr << "fjdem: " << e.what() << '\n';
  }
}

void OutputFile::write_specimen(const SpecimenData& specimen) {
  Impl& m = *impl_;
  m.require_declaring("write the specimen");
  if (m.specimen_written) m.misuse("the specimen is already written");
  if (m.appending) {  // the file holds it since the run began
    m.specimen_written = true;
    return;
  }
  if (specimen.dimension != 2 && specimen.dimension != 3) {
    m.misuse("specimen dimension " + std::to_string(specimen.dimension) + " is not 2 or 3");
  }
  const std::size_t n = specimen.count();
  if (specimen.x.size() != n * static_cast<std::size_t>(specimen.dimension)) {
    m.misuse("specimen has " + std::to_string(specimen.x.size()) + " coordinates for " +
             std::to_string(n) + " radii in " + std::to_string(specimen.dimension) + "D");
  }
  Hid group = m.create_group(m.file.get(), "specimen", "/specimen");
  const hid_t g = group.get();
  const std::string name = "/specimen";
  m.write_attribute(g, name, "dimension", specimen.dimension);
  m.write_attribute(g, name, "shape", specimen.shape);
  m.write_attribute(g, name, "width", specimen.width);
  m.write_attribute(g, name, "depth", specimen.depth);
  m.write_attribute(g, name, "height", specimen.height);
  m.write_attribute(g, name, "porosity", specimen.porosity);
  m.write_attribute(g, name, "coordination", specimen.coordination);
  m.write_attribute(g, name, "locked_in_stress", specimen.locked_in_stress);
  m.write_attribute(g, name, "mean_overlap_ratio", specimen.mean_overlap_ratio);
  m.write_attribute(g, name, "floaters_removed", specimen.floaters_removed);
  m.write_attribute(g, name, "seed", specimen.seed);
  m.write_attribute(g, name, "count", static_cast<std::uint64_t>(n));
  m.write_doubles(g, "x", "/specimen/x", {n, static_cast<hsize_t>(specimen.dimension)},
                  specimen.x);
  m.write_doubles(g, "radius", "/specimen/radius", {n}, specimen.radius);
  m.specimen_written = true;
}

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

void OutputFile::define_frames(std::size_t particles, const std::vector<FrameField>& fields) {
  Impl& m = *impl_;
  m.require_declaring("define the frames");
  if (m.frames_defined) m.misuse("the frames are already defined");
  if (particles == 0) m.misuse("frames of 0 particles");
  std::set<std::string> seen{"step", "time"};
  for (const auto& field : fields) {
    if (!valid_name(field.name)) {
      m.misuse("frame field name \"" + field.name + "\" is empty or holds a '/'");
    }
    if (!seen.insert(field.name).second) {
      m.misuse("frame field \"" + field.name + "\" is given twice or is named step or time");
    }
    if (field.components < 1) {
      m.misuse("frame field \"" + field.name + "\" has " + std::to_string(field.components) +
               " components");
    }
    if (particles * static_cast<hsize_t>(field.components) * sizeof(double) > kMaxChunkBytes) {
      m.misuse("frame field \"" + field.name + "\" needs a chunk over HDF5's 4 GiB limit");
    }
  }
  Hid group = m.create_group(m.file.get(), "frames", "/frames");
  m.step = m.create_series(group.get(), "step", "/frames/step", H5T_STD_I64LE,
                           H5T_NATIVE_INT64, &kMissingStep, {}, kFramesPerChunk, false);
  m.time = m.create_series(group.get(), "time", "/frames/time", H5T_IEEE_F64LE,
                           H5T_NATIVE_DOUBLE, &kMissing, {}, kFramesPerChunk, false);
  for (const auto& field : fields) {
    std::vector<hsize_t> record{particles};
    if (field.components > 1) record.push_back(static_cast<hsize_t>(field.components));
    m.field_series.push_back(m.create_series(group.get(), field.name, "/frames/" + field.name,
                                             H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &kMissing,
                                             record, 1, true));
  }
  m.particles = particles;
  m.fields = fields;
  m.frames_defined = true;
}

void OutputFile::start() {
  Impl& m = *impl_;
  m.require_declaring("start SWMR writing");
  if (m.appending) m.cut_back_to_checkpoint();
  m.check(H5Fstart_swmr_write(m.file.get()), "start SWMR writing");
  m.started = true;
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

void OutputFile::define_frame_rows(const std::string& group, const std::vector<RowField>& fields) {
  Impl& m = *impl_;
  m.require_declaring("define frame rows \"" + group + "\"");
  if (!valid_name(group)) m.misuse("frame-rows group name \"" + group + "\" is empty or holds a '/'");
  if (kReservedGroups.count(group) != 0 || m.tables.count(group) != 0 || m.frame_rows.count(group) != 0) {
    m.misuse("frame-rows group name \"" + group + "\" is taken by /" + group);
  }
  if (fields.empty()) m.misuse("frame-rows group \"" + group + "\" has no fields");
  std::set<std::string> seen{"offset", "count"};
  for (const auto& field : fields) {
    if (!valid_name(field.name) || field.components < 1 || !seen.insert(field.name).second) {
      m.misuse("field \"" + field.name + "\" of frame-rows group \"" + group +
               "\": empty, holding a '/', repeated, named offset or count, or without components");
    }
  }
  FrameRows f;
  f.fields = fields;
  const std::string full = "/" + group;
  Hid handle = m.create_group(m.file.get(), group, full);
  std::vector<std::string> names;
  for (const auto& field : fields) names.push_back(field.name);
  m.write_attribute(handle.get(), full, "fields", names);
  f.offset = m.create_series(handle.get(), "offset", full + "/offset", H5T_STD_I64LE, H5T_NATIVE_INT64,
                             &kMissingStep, {}, kFramesPerChunk, false);
  f.count = m.create_series(handle.get(), "count", full + "/count", H5T_STD_I64LE, H5T_NATIVE_INT64,
                            &kMissingStep, {}, kFramesPerChunk, false);
  for (const auto& field : fields) {
    std::vector<hsize_t> record;
    if (field.components > 1) record.push_back(static_cast<hsize_t>(field.components));
    if (field.integer) {
      f.series.push_back(m.create_series(handle.get(), field.name, full + "/" + field.name, H5T_STD_I64LE,
                                         H5T_NATIVE_INT64, &kMissingStep, record, kFrameRowsPerChunk, true));
    } else {
      f.series.push_back(m.create_series(handle.get(), field.name, full + "/" + field.name, H5T_IEEE_F64LE,
                                         H5T_NATIVE_DOUBLE, &kMissing, record, kFrameRowsPerChunk, true));
    }
  }
  m.frame_rows.emplace(group, std::move(f));
}

void OutputFile::append_frame_rows(const std::string& group, std::size_t rows, const std::vector<RowValues>& data) {
  Impl& m = *impl_;
  m.require_started("append frame rows");
  auto it = m.frame_rows.find(group);
  if (it == m.frame_rows.end()) m.misuse("no frame-rows group \"" + group + "\"");
  FrameRows& f = it->second;
  if (data.size() != f.fields.size()) {
    m.misuse("frame rows of " + std::to_string(data.size()) + " fields for \"" + group + "\", defined with " +
             std::to_string(f.fields.size()));
  }
  for (std::size_t k = 0; k < data.size(); ++k) {
    const RowField& field = f.fields[k];
    const std::size_t expected = rows * static_cast<std::size_t>(field.components);
    const std::size_t given = field.integer ? data[k].integer.size() : data[k].real.size();
    if (given != expected) {
      m.misuse("field \"" + field.name + "\" of \"" + group + "\" has " + std::to_string(given) + " values, expected " +
               std::to_string(expected));
    }
  }
  // Fields first, then the frame's offset and count: a reader trusts a frame only once its count
  // is there (docs/output.md, After a kill).
  if (rows > 0) {
    for (std::size_t k = 0; k < data.size(); ++k) {
      if (f.fields[k].integer) m.append(f.series[k], rows, H5T_NATIVE_INT64, data[k].integer.data());
      else m.append(f.series[k], rows, H5T_NATIVE_DOUBLE, data[k].real.data());
    }
  }
  const std::int64_t offset = f.rows, count = static_cast<std::int64_t>(rows);
  m.append(f.offset, 1, H5T_NATIVE_INT64, &offset);
  m.append(f.count, 1, H5T_NATIVE_INT64, &count);
  f.rows += count;
}

std::uint64_t OutputFile::rows(const std::string& table) const {
  auto it = impl_->tables.find(table);
  return it == impl_->tables.end() ? 0 : it->second.rows;
}

std::vector<std::string> OutputFile::columns(const std::string& table) const {
  auto it = impl_->tables.find(table);
  return it == impl_->tables.end() ? std::vector<std::string>{} : it->second.column_names;
}

std::vector<double> OutputFile::written(const std::string& dataset) const {
  Impl& m = *impl_;
  m.require_open("read " + dataset);
  std::vector<double> values;
  m.for_each_series([&](Series& series) {
    if (series.name != dataset || !series.record.empty() || series.size == 0) return;
    values.resize(series.size);
    const hsize_t start = 0, count = series.size;
    Hid file_space(m.check(H5Dget_space(series.dataset.get()), "read " + dataset), H5Sclose);
    m.check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, &start, nullptr, &count, nullptr), "read " + dataset);
    Hid memory_space(m.check(H5Screate_simple(1, &count, nullptr), "read " + dataset), H5Sclose);
    m.check(H5Dread(series.dataset.get(), H5T_NATIVE_DOUBLE, memory_space.get(), file_space.get(), H5P_DEFAULT,
                    values.data()),
            "read " + dataset);
  });
  return values;
}

void OutputFile::append_frame(std::int64_t step, double time,
                              const std::vector<std::vector<double>>& data) {
  Impl& m = *impl_;
  m.require_started("append a frame");
  if (!m.frames_defined) m.misuse("cannot append a frame: no define_frames()");
  if (data.size() != m.fields.size()) {
    m.misuse("a frame of " + std::to_string(data.size()) + " fields, defined with " +
             std::to_string(m.fields.size()));
  }
  for (std::size_t f = 0; f < data.size(); ++f) {
    const std::size_t expected = m.particles * static_cast<std::size_t>(m.fields[f].components);
    if (data[f].size() != expected) {
      m.misuse("frame field \"" + m.fields[f].name + "\" has " + std::to_string(data[f].size()) +
               " values, expected " + std::to_string(expected));
    }
  }
  // A kill before the flush below may leave these datasets of different lengths, with entries
  // that read as the fill value; readers keep the complete frames (docs/output.md, After a kill).
  for (std::size_t f = 0; f < data.size(); ++f) {
    m.append(m.field_series[f], 1, H5T_NATIVE_DOUBLE, data[f].data());
  }
  m.append(m.time, 1, H5T_NATIVE_DOUBLE, &time);
  m.append(m.step, 1, H5T_NATIVE_INT64, &step);
  m.flush();
}

void OutputFile::flush() {
  impl_->require_open("flush");
  impl_->flush();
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

void OutputFile::close() {
  Impl& m = *impl_;
  if (m.closed) return;
  // Marked first, so that a failed flush is reported once, not again by the destructor.
  m.closed = true;
  m.flush();
  m.tables.clear();
  m.frame_rows.clear();
  m.field_series.clear();
  m.step.dataset.reset();
  m.time.dataset.reset();
  if (m.file.reset() < 0) m.fail("close the file");
}

const std::string& OutputFile::path() const { return impl_->path; }

namespace {

// Reading side of /specimen; every failure is an InputError naming the file and what is wrong.
struct SpecimenReader {
  std::string path;
  Hid file;

  InputError error(const std::string& what) const {
    return InputError("specimen.load_from = \"" + path + "\": " + what);
  }

  Hid open_attribute(hid_t group, const char* name, H5T_class_t expected) const {
    if (H5Aexists(group, name) <= 0) throw error("/specimen has no attribute " + std::string(name));
    Hid attribute(H5Aopen(group, name, H5P_DEFAULT), H5Aclose);
    Hid space(H5Aget_space(attribute.get()), H5Sclose);
    Hid type(H5Aget_type(attribute.get()), H5Tclose);
    const H5T_class_t type_class = type.valid() ? H5Tget_class(type.get()) : H5T_NO_CLASS;
    const bool numeric_ok = expected != H5T_STRING &&
                            (type_class == H5T_INTEGER || type_class == H5T_FLOAT);
    if (!space.valid() || H5Sget_simple_extent_npoints(space.get()) != 1 ||
        (!numeric_ok && type_class != expected)) {
      hdf5_message();
      throw error("attribute /specimen@" + std::string(name) + " is not a single " +
                  (expected == H5T_STRING ? "string" : "number"));
    }
    return attribute;
  }

  template <class T>
  T number(hid_t group, const char* name, hid_t memory_type) const {
    Hid attribute = open_attribute(group, name, H5T_FLOAT);
    T value{};
    if (H5Aread(attribute.get(), memory_type, &value) < 0) {
      throw error("cannot read attribute /specimen@" + std::string(name) + ": " + hdf5_message());
    }
    return value;
  }

  std::string text(hid_t group, const char* name) const {
    Hid attribute = open_attribute(group, name, H5T_STRING);
    Hid type(H5Aget_type(attribute.get()), H5Tclose);
    std::string value;
    bool ok = false;
    if (H5Tis_variable_str(type.get()) > 0) {
      Hid memory_type = string_type();
      char* buffer = nullptr;
      ok = H5Aread(attribute.get(), memory_type.get(), &buffer) >= 0;
      if (ok && buffer != nullptr) value = buffer;
      if (buffer != nullptr) H5free_memory(buffer);
    } else {
      std::vector<char> buffer(H5Tget_size(type.get()) + 1, '\0');
      ok = H5Aread(attribute.get(), type.get(), buffer.data()) >= 0;
      value = buffer.data();
    }
    if (!ok) {
      throw error("cannot read attribute /specimen@" + std::string(name) + ": " + hdf5_message());
    }
    return value;
  }

  std::vector<double> doubles(hid_t group, const char* name,
                              const std::vector<hsize_t>& expected) const {
    const std::string full = "/specimen/" + std::string(name);
    if (H5Lexists(group, name, H5P_DEFAULT) <= 0) throw error("no dataset " + full);
    Hid dataset(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
    if (!dataset.valid()) throw error("cannot open " + full + ": " + hdf5_message());
    Hid space(H5Dget_space(dataset.get()), H5Sclose);
    Hid type(H5Dget_type(dataset.get()), H5Tclose);
    std::vector<hsize_t> dims(expected.size());
    const int rank = space.valid() ? H5Sget_simple_extent_ndims(space.get()) : -1;
    if (rank == static_cast<int>(expected.size())) {
      H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
    }
    if (rank != static_cast<int>(expected.size()) || dims != expected) {
      std::string shape;
      for (hsize_t d : expected) shape += (shape.empty() ? "" : " x ") + std::to_string(d);
      hdf5_message();
      throw error(full + " does not have the shape " + shape + " given by /specimen@count");
    }
    if (!type.valid() || H5Tget_class(type.get()) != H5T_FLOAT) {
      hdf5_message();
      throw error(full + " does not hold floating-point numbers");
    }
    std::size_t n = 1;
    for (hsize_t d : expected) n *= d;
    std::vector<double> values(n);
    if (n > 0 && H5Dread(dataset.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT,
                         values.data()) < 0) {
      throw error("cannot read " + full + ": " + hdf5_message());
    }
    return values;
  }
};

}  // namespace

SpecimenData read_specimen(const std::string& path) {
  silence_hdf5_errors();
  SpecimenReader reader{path, {}};
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw reader.error("no such file");
  // A file closed properly opens read-only; one that is being written, or was written by a
  // killed run after start(), still carries the SWMR-writer mark and opens only as SWMR reader.
  reader.file = Hid(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!reader.file.valid()) {
    const std::string first = hdf5_message();
    Hid access_list(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_metadata_read_attempts(access_list.get(), kSwmrReadAttempts);
    reader.file = Hid(
        H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, access_list.get()), H5Fclose);
    if (!reader.file.valid()) {
      hdf5_message();
      throw reader.error("not a readable HDF5 file: " + first);
    }
  }
  if (H5Lexists(reader.file.get(), "specimen", H5P_DEFAULT) <= 0) {
    hdf5_message();
    throw reader.error("no group /specimen (the file holds no packed specimen)");
  }
  Hid group(H5Gopen2(reader.file.get(), "specimen", H5P_DEFAULT), H5Gclose);
  if (!group.valid()) throw reader.error("cannot open /specimen: " + hdf5_message());
  const hid_t g = group.get();

  SpecimenData s;
  s.dimension = reader.number<int>(g, "dimension", H5T_NATIVE_INT);
  if (s.dimension != 2 && s.dimension != 3) {
    throw reader.error("/specimen@dimension is " + std::to_string(s.dimension) + ", not 2 or 3");
  }
  s.shape = reader.text(g, "shape");
  s.width = reader.number<double>(g, "width", H5T_NATIVE_DOUBLE);
  s.depth = reader.number<double>(g, "depth", H5T_NATIVE_DOUBLE);
  s.height = reader.number<double>(g, "height", H5T_NATIVE_DOUBLE);
  s.porosity = reader.number<double>(g, "porosity", H5T_NATIVE_DOUBLE);
  s.coordination = reader.number<double>(g, "coordination", H5T_NATIVE_DOUBLE);
  s.locked_in_stress = reader.number<double>(g, "locked_in_stress", H5T_NATIVE_DOUBLE);
  s.mean_overlap_ratio = reader.number<double>(g, "mean_overlap_ratio", H5T_NATIVE_DOUBLE);
  s.floaters_removed = reader.number<int>(g, "floaters_removed", H5T_NATIVE_INT);
  s.seed = reader.number<std::uint64_t>(g, "seed", H5T_NATIVE_UINT64);
  const auto count = reader.number<std::uint64_t>(g, "count", H5T_NATIVE_UINT64);
  s.radius = reader.doubles(g, "radius", {count});
  s.x = reader.doubles(g, "x", {count, static_cast<hsize_t>(s.dimension)});
  return s;
}

}  // namespace fjdem
