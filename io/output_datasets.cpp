// Creating and writing the datasets and attributes of the output file: the steps every
// declaration and append of OutputFile (io/output.hpp) is made of.
#include <algorithm>
#include <string>
#include <vector>

#include "io/hdf5.hpp"
#include "io/output_detail.hpp"

namespace fjdem {

using detail::Series;
using detail::string_type;

namespace detail {

Hid string_type() {
  Hid type(H5Tcopy(H5T_C_S1), H5Tclose);
  if (type.valid()) {
    H5Tset_size(type.get(), H5T_VARIABLE);
    H5Tset_cset(type.get(), H5T_CSET_UTF8);
  }
  return type;
}

}  // namespace detail

Hid OutputFile::Impl::create_group(hid_t parent, const std::string& name, const std::string& full) {
  if (appending) return Hid(check(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), "open group " + full), H5Gclose);
  return Hid(check(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                   "create group " + full),
             H5Gclose);
}

// Writes a scalar attribute of a fixed-size type.
void OutputFile::Impl::write_attribute(hid_t object, const std::string& object_name, const char* name,
                                       hid_t file_type, hid_t memory_type, const void* value) {
  if (appending) return;  // written when the file was created
  const std::string what = "write attribute " + object_name + "@" + name;
  Hid space(check(H5Screate(H5S_SCALAR), what), H5Sclose);
  Hid attribute(check(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                      what),
                H5Aclose);
  check(H5Awrite(attribute.get(), memory_type, value), what);
}
void OutputFile::Impl::write_attribute(hid_t object, const std::string& object_name, const char* name, double v) {
  write_attribute(object, object_name, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &v);
}
void OutputFile::Impl::write_attribute(hid_t object, const std::string& object_name, const char* name, int v) {
  write_attribute(object, object_name, name, H5T_STD_I32LE, H5T_NATIVE_INT, &v);
}
void OutputFile::Impl::write_attribute(hid_t object, const std::string& object_name, const char* name,
                                       std::uint64_t v) {
  write_attribute(object, object_name, name, H5T_STD_U64LE, H5T_NATIVE_UINT64, &v);
}
void OutputFile::Impl::write_attribute(hid_t object, const std::string& object_name, const char* name,
                                       const std::string& v) {
  Hid type = string_type();
  check(type.get(), "make a string type");
  const char* text = v.c_str();
  write_attribute(object, object_name, name, type.get(), type.get(), &text);
}
// A 1D attribute of variable-length strings.
void OutputFile::Impl::write_attribute(hid_t object, const std::string& object_name, const char* name,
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
void OutputFile::Impl::write_doubles(hid_t parent, const std::string& name, const std::string& full,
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
void OutputFile::Impl::write_string(hid_t parent, const std::string& name, const std::string& full,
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
void OutputFile::Impl::write_strings(hid_t parent, const std::string& name, const std::string& full,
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
Series OutputFile::Impl::create_series(hid_t parent, const std::string& name, const std::string& full,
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
Series OutputFile::Impl::open_series(hid_t parent, const std::string& name, const std::string& full,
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

// Extends the dataset by `count` entries and writes them (row-major, `memory_type`).
void OutputFile::Impl::append(Series& series, hsize_t count, hid_t memory_type, const void* data) {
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

}  // namespace fjdem
