// Checkpoint files (docs/checkpoint.md): the writer (a temporary file, sealed, fsync'ed and
// renamed) and the reader (once the seal is verified). The seal is io/checkpoint_seal.cpp.
#include "io/checkpoint.hpp"

#include <cstdio>
#include <filesystem>

#include "core/errors.hpp"
#include "io/checkpoint_detail.hpp"
#include "io/hdf5.hpp"

namespace fjdem {

using detail::fsync_folder;
using detail::kCheckpointFormat;
using detail::kSealBytes;
using detail::system_message;
using detail::verify_seal;

namespace {

namespace fs = std::filesystem;

hid_t file_type_of(detail::Element e) {
  switch (e) {
    case detail::Element::kFloat64: return H5T_IEEE_F64LE;
    case detail::Element::kInt32: return H5T_STD_I32LE;
    case detail::Element::kInt64: return H5T_STD_I64LE;
    case detail::Element::kUInt64: return H5T_STD_U64LE;
    default: return H5T_STD_U8LE;
  }
}

hid_t memory_type_of(detail::Element e) {
  switch (e) {
    case detail::Element::kFloat64: return H5T_NATIVE_DOUBLE;
    case detail::Element::kInt32: return H5T_NATIVE_INT32;
    case detail::Element::kInt64: return H5T_NATIVE_INT64;
    case detail::Element::kUInt64: return H5T_NATIVE_UINT64;
    default: return H5T_NATIVE_UINT8;
  }
}

const char* element_name(detail::Element e) {
  switch (e) {
    case detail::Element::kFloat64: return "float64";
    case detail::Element::kInt32: return "int32";
    case detail::Element::kInt64: return "int64";
    case detail::Element::kUInt64: return "uint64";
    default: return "uint8";
  }
}

// Does the stored type hold the element kind exactly (class, size, sign)?
bool same_element(hid_t stored, detail::Element e) {
  const H5T_class_t cls = H5Tget_class(stored);
  const std::size_t size = H5Tget_size(stored);
  const hid_t want = file_type_of(e);
  if (cls != H5Tget_class(want) || size != H5Tget_size(want)) return false;
  return cls != H5T_INTEGER || H5Tget_sign(stored) == H5Tget_sign(want);
}

Hid string_type() {
  Hid type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  return type;
}

}  // namespace

// ---- Writer ----------------------------------------------------------------------------------

struct CheckpointWriter::Impl {
  std::string path, temporary;
  Hid file;
  std::vector<Hid> groups;  // the current group is groups.back() (or the file)
  std::vector<std::string> names;
  bool committed = false;
  std::uint64_t bytes = 0;

  hid_t current() const { return groups.empty() ? file.get() : groups.back().get(); }
  std::string where(const std::string& name) const {
    std::string full;
    for (const auto& n : names) full += "/" + n;
    return full + "/" + name;
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw RuntimeError("checkpoint \"" + temporary + "\": cannot " + what + ": " + hdf5_message());
  }
  template <class T>
  T check(T status, const std::string& what) const {
    if (status < 0) fail(what);
    return status;
  }
  void attribute(const std::string& name, hid_t file_type, hid_t memory_type, const void* value) {
    const std::string what = "write attribute " + where(name);
    Hid space(check(H5Screate(H5S_SCALAR), what), H5Sclose);
    Hid a(check(H5Acreate2(current(), name.c_str(), file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), what),
             H5Aclose);
    check(H5Awrite(a.get(), memory_type, value), what);
  }
};

CheckpointWriter::CheckpointWriter(const std::string& path) : impl_(std::make_unique<Impl>()) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  impl_->path = path;
  impl_->temporary = path + ".tmp";
  // The latest format checksums every piece of metadata; the user block holds the seal.
  Hid access(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  Hid creation(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  if (H5Pset_libver_bounds(access.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST) < 0 ||
      H5Pset_userblock(creation.get(), kSealBytes) < 0)
    impl_->fail("set up the file properties");
  impl_->file = Hid(H5Fcreate(impl_->temporary.c_str(), H5F_ACC_TRUNC, creation.get(), access.get()), H5Fclose);
  if (!impl_->file.valid()) impl_->fail("create the file");
  value("format", kCheckpointFormat);
}

CheckpointWriter::~CheckpointWriter() {
  if (impl_->committed) return;
  impl_->groups.clear();
  impl_->file.reset();
  std::remove(impl_->temporary.c_str());  // never leave a half-written checkpoint behind
}

void CheckpointWriter::enter(const std::string& name) {
  Impl& m = *impl_;
  Hid g(m.check(H5Gcreate2(m.current(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                   "create group " + m.where(name)),
           H5Gclose);
  m.groups.push_back(std::move(g));
  m.names.push_back(name);
}

void CheckpointWriter::leave() {
  if (impl_->groups.empty()) return;  // a guard that outlived commit()
  impl_->groups.pop_back();
  impl_->names.pop_back();
}

void CheckpointWriter::value(const std::string& name, double v) {
  impl_->attribute(name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &v);
}

void CheckpointWriter::integer(const std::string& name, std::int64_t v) {
  impl_->attribute(name, H5T_STD_I64LE, H5T_NATIVE_INT64, &v);
}

void CheckpointWriter::value(const std::string& name, const std::string& v) {
  Hid type = string_type();
  const char* text = v.c_str();
  impl_->attribute(name, type.get(), type.get(), &text);
}

void CheckpointWriter::array(const std::string& name, detail::Element element, const std::vector<std::uint64_t>& dims,
                             const void* data) {
  Impl& m = *impl_;
  const std::string what = "write dataset " + m.where(name);
  std::vector<hsize_t> shape(dims.begin(), dims.end());
  Hid space(m.check(shape.empty() ? H5Screate(H5S_SCALAR)
                                     : H5Screate_simple(static_cast<int>(shape.size()), shape.data(), nullptr),
                       what),
               H5Sclose);
  Hid set(m.check(H5Dcreate2(m.current(), name.c_str(), file_type_of(element), space.get(), H5P_DEFAULT,
                                H5P_DEFAULT, H5P_DEFAULT),
                     what),
             H5Dclose);
  std::uint64_t count = 1;
  for (auto d : dims) count *= d;
  if (count > 0) m.check(H5Dwrite(set.get(), memory_type_of(element), H5S_ALL, H5S_ALL, H5P_DEFAULT, data), what);
}

void CheckpointWriter::strings(const std::string& name, const std::vector<std::string>& values) {
  Impl& m = *impl_;
  const std::string what = "write dataset " + m.where(name);
  Hid type = string_type();
  const hsize_t n = values.size();
  Hid space(m.check(H5Screate_simple(1, &n, nullptr), what), H5Sclose);
  Hid set(m.check(H5Dcreate2(m.current(), name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT,
                                H5P_DEFAULT),
                     what),
             H5Dclose);
  std::vector<const char*> texts;
  for (const auto& s : values) texts.push_back(s.c_str());
  if (n > 0) m.check(H5Dwrite(set.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, texts.data()), what);
}

void CheckpointWriter::commit() {
  Impl& m = *impl_;
  m.groups.clear();
  m.names.clear();
  if (m.file.reset() < 0) m.fail("close the file");
  seal_checkpoint(m.temporary);  // also fsyncs the file
  if (std::rename(m.temporary.c_str(), m.path.c_str()) != 0)
    throw RuntimeError("checkpoint \"" + m.path + "\": cannot rename \"" + m.temporary + "\" to it: " +
                       system_message());
  m.committed = true;
  fsync_folder(m.path);
  std::error_code ec;
  m.bytes = fs::file_size(m.path, ec);
}

std::uint64_t CheckpointWriter::bytes() const { return impl_->bytes; }

// ---- Reader ----------------------------------------------------------------------------------

struct CheckpointReader::Impl {
  std::string path;
  Hid file;
  std::vector<Hid> groups;
  std::vector<std::string> names;

  hid_t current() const { return groups.empty() ? file.get() : groups.back().get(); }
  std::string where(const std::string& name) const {
    std::string full;
    for (const auto& n : names) full += "/" + n;
    return full + "/" + name;
  }
};

CheckpointReader::CheckpointReader(const std::string& path) : impl_(std::make_unique<Impl>()) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  impl_->path = path;
  verify_seal(path);
  impl_->file = Hid(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!impl_->file.valid()) fail("sealed, but HDF5 cannot open it: " + hdf5_message());
  if (integer("format") != kCheckpointFormat) fail("not checkpoint format " + std::to_string(kCheckpointFormat));
}

CheckpointReader::~CheckpointReader() = default;

const std::string& CheckpointReader::path() const { return impl_->path; }

void CheckpointReader::fail(const std::string& what) const {
  throw InputError("checkpoint \"" + impl_->path + "\": " + what);
}

bool CheckpointReader::has_group(const std::string& name) const {
  const hid_t at = impl_->current();
  if (H5Lexists(at, name.c_str(), H5P_DEFAULT) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    return false;
  }
  Hid g(H5Gopen2(at, name.c_str(), H5P_DEFAULT), H5Gclose);
  H5Eclear2(H5E_DEFAULT);
  return g.valid();
}

void CheckpointReader::enter(const std::string& name) {
  Impl& m = *impl_;
  if (!has_group(name)) fail("no group " + m.where(name));
  Hid g(H5Gopen2(m.current(), name.c_str(), H5P_DEFAULT), H5Gclose);
  if (!g.valid()) fail("cannot open group " + m.where(name) + ": " + hdf5_message());
  m.groups.push_back(std::move(g));
  m.names.push_back(name);
}

void CheckpointReader::leave() {
  impl_->groups.pop_back();
  impl_->names.pop_back();
}

namespace {

Hid open_attribute(const CheckpointReader& r, hid_t at, const std::string& name, const std::string& full) {
  if (H5Aexists(at, name.c_str()) <= 0) r.fail("no attribute " + full);
  Hid a(H5Aopen(at, name.c_str(), H5P_DEFAULT), H5Aclose);
  if (!a.valid()) r.fail("cannot open attribute " + full + ": " + hdf5_message());
  return a;
}

}  // namespace

double CheckpointReader::real(const std::string& name) const {
  const std::string full = impl_->where(name);
  Hid a = open_attribute(*this, impl_->current(), name, full);
  Hid type(H5Aget_type(a.get()), H5Tclose);
  double v = 0;
  if (H5Tget_class(type.get()) != H5T_FLOAT || H5Aread(a.get(), H5T_NATIVE_DOUBLE, &v) < 0)
    fail("attribute " + full + " is not a readable float64");
  return v;
}

std::int64_t CheckpointReader::integer(const std::string& name) const {
  const std::string full = impl_->where(name);
  Hid a = open_attribute(*this, impl_->current(), name, full);
  Hid type(H5Aget_type(a.get()), H5Tclose);
  std::int64_t v = 0;
  if (H5Tget_class(type.get()) != H5T_INTEGER || H5Aread(a.get(), H5T_NATIVE_INT64, &v) < 0)
    fail("attribute " + full + " is not a readable integer");
  return v;
}

std::string CheckpointReader::text(const std::string& name) const {
  const std::string full = impl_->where(name);
  Hid a = open_attribute(*this, impl_->current(), name, full);
  Hid type(H5Aget_type(a.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) <= 0)
    fail("attribute " + full + " is not a string");
  Hid memory = string_type();
  char* buffer = nullptr;
  if (H5Aread(a.get(), memory.get(), &buffer) < 0) fail("cannot read attribute " + full + ": " + hdf5_message());
  std::string v = buffer ? buffer : "";
  if (buffer) H5free_memory(buffer);
  return v;
}

std::vector<std::uint64_t> CheckpointReader::shape(const std::string& name) const {
  const std::string full = impl_->where(name);
  if (H5Lexists(impl_->current(), name.c_str(), H5P_DEFAULT) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    fail("no dataset " + full);
  }
  Hid set(H5Dopen2(impl_->current(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!set.valid()) fail("cannot open dataset " + full + ": " + hdf5_message());
  Hid space(H5Dget_space(set.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) fail("cannot read the shape of " + full);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  return std::vector<std::uint64_t>(dims.begin(), dims.end());
}

void CheckpointReader::require_shape(const std::string& name, const std::vector<std::uint64_t>& expected) const {
  const auto dims = shape(name);
  if (dims == expected) return;
  auto text = [](const std::vector<std::uint64_t>& d) {
    std::string s = "(";
    for (std::size_t k = 0; k < d.size(); ++k) s += (k ? ", " : "") + std::to_string(d[k]);
    return s + ")";
  };
  fail(impl_->where(name) + " has the shape " + text(dims) + ", this run needs " + text(expected) +
       " (a checkpoint of another scene or specimen?)");
}

void CheckpointReader::wrong_rank(const std::string& name, int rank) const {
  fail(impl_->where(name) + " does not have rank " + std::to_string(rank));
}

void CheckpointReader::wrong_record(const std::string& name, std::size_t bytes) const {
  fail(impl_->where(name) + " does not hold records of " + std::to_string(bytes) +
       " bytes (written by another build of fjdem?)");
}

void CheckpointReader::array(const std::string& name, detail::Element element, void* out) const {
  const std::string full = impl_->where(name);
  Hid set(H5Dopen2(impl_->current(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!set.valid()) fail("cannot open dataset " + full + ": " + hdf5_message());
  Hid type(H5Dget_type(set.get()), H5Tclose);
  if (!same_element(type.get(), element)) fail(full + " does not hold " + element_name(element) + " values");
  Hid space(H5Dget_space(set.get()), H5Sclose);
  if (H5Sget_simple_extent_npoints(space.get()) == 0) return;
  if (H5Dread(set.get(), memory_type_of(element), H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0)
    fail("cannot read " + full + ": " + hdf5_message());
}

std::vector<std::string> CheckpointReader::strings(const std::string& name) const {
  const std::string full = impl_->where(name);
  const auto dims = shape(name);
  if (dims.size() != 1) wrong_rank(name, 1);
  Hid set(H5Dopen2(impl_->current(), name.c_str(), H5P_DEFAULT), H5Dclose);
  Hid type(H5Dget_type(set.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) <= 0)
    fail(full + " does not hold strings");
  std::vector<char*> buffers(dims[0], nullptr);
  Hid memory = string_type();
  if (!buffers.empty() && H5Dread(set.get(), memory.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffers.data()) < 0)
    fail("cannot read " + full + ": " + hdf5_message());
  std::vector<std::string> values;
  for (char* b : buffers) {
    values.emplace_back(b ? b : "");
    if (b) H5free_memory(b);
  }
  return values;
}

}  // namespace fjdem
