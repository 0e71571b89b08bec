// HDF5 output of a run, written in single-writer/multiple-reader (SWMR) mode. The layout and the
// reasons for SWMR are in docs/output.md. Here the file as a whole (create or reopen, start,
// flush, close); its tables, frames and specimen are io/output_tables.cpp, output_frames.cpp and
// output_specimen.cpp, the dataset steps they share io/output_datasets.cpp.
#include "io/output.hpp"

#include <unistd.h>

#include <ctime>
#include <filesystem>
#include <iostream>
#include <map>

#include "core/errors.hpp"
#include "io/hdf5.hpp"
#include "io/output_detail.hpp"
#include "io/text.hpp"

namespace fjdem {

using detail::Series;
using detail::string_type;

namespace {

// Metadata is allocated in pages of this size, so that no piece of it straddles a page of the
// operating system: a write() cut short by SIGKILL stops at such a page boundary, and a piece
// of metadata cut in two would fail its checksum for every later reader (docs/output.md).
constexpr hsize_t kFilePageBytes = 4096;

std::string iso_time_now() {
  std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

}  // namespace

// At a restart: every appendable dataset back to its length at the checkpoint.
void OutputFile::Impl::cut_back_to_checkpoint() {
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

void OutputFile::Impl::flush() {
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
  if (const std::string problem = not_a_regular_file(path); !problem.empty())
    throw InputError(key + problem + ": a restart goes on appending to the output its checkpoint was taken with");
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

void OutputFile::start() {
  Impl& m = *impl_;
  m.require_declaring("start SWMR writing");
  if (m.appending) m.cut_back_to_checkpoint();
  m.check(H5Fstart_swmr_write(m.file.get()), "start SWMR writing");
  m.started = true;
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

void OutputFile::flush() {
  impl_->require_open("flush");
  impl_->flush();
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

}  // namespace fjdem
