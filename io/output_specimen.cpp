// /specimen of an output file: written by OutputFile::write_specimen (`fjdem pack`, every run),
// read back by read_specimen (`specimen.load_from`).
#include <filesystem>
#include <string>
#include <vector>

#include "core/errors.hpp"
#include "io/hdf5.hpp"
#include "io/output.hpp"
#include "io/output_detail.hpp"
#include "io/text.hpp"

namespace fjdem {

using detail::string_type;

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

namespace {

// A SWMR reader retries a piece of metadata whose checksum fails, doubling a nanosecond sleep
// each time; HDF5's default of 100 attempts would wait for ever on a file whose writer died
// mid-write. 20 attempts wait a few milliseconds in all, plenty for a live writer.
constexpr unsigned kSwmrReadAttempts = 20;

// Reading side of /specimen; every failure is an InputError naming the file and what is wrong.
struct SpecimenReader {
  std::string key;  // what named the file: specimen.load_from, or the output of a restart
  std::string path;
  Hid file;

  InputError error(const std::string& what) const {
    return InputError(key + " = \"" + path + "\": " + what);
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

SpecimenData read_specimen(const std::string& path, const std::string& key) {
  silence_hdf5_errors();
  SpecimenReader reader{key, path, {}};
  std::error_code ec;
  if (const std::string problem = not_a_regular_file(path); !problem.empty()) throw reader.error(problem);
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
