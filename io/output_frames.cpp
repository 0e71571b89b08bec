// The frames of the output file (docs/output.md, Frames): particle frames of a fixed size under
// /frames, and groups of frames whose row count changes from frame to frame (joint_frames).
#include <set>
#include <string>
#include <vector>

#include "io/hdf5.hpp"
#include "io/output.hpp"
#include "io/output_detail.hpp"

namespace fjdem {

using detail::FrameRows;
using detail::kMissing;
using detail::kMissingStep;
using detail::kReservedGroups;
using detail::valid_name;

namespace {

// Entries per chunk of /frames/step and /frames/time.
constexpr hsize_t kFramesPerChunk = 64;
// Rows per chunk of a frame-rows field (joint_frames): a frame of a few thousand joints fills
// about one chunk, which deflate then compresses well.
constexpr hsize_t kFrameRowsPerChunk = 4096;
// HDF5 refuses chunks of 4 GiB or more.
constexpr hsize_t kMaxChunkBytes = 0xFFFFFFFFull;

}  // namespace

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

}  // namespace fjdem
