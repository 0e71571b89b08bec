// Checkpoint files (docs/checkpoint.md): HDF5 with a seal in the user block, written to a
// temporary file, fsync'ed and renamed.
#include "io/checkpoint.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <filesystem>

#include "core/errors.hpp"
#include "io/hdf5.hpp"

namespace fjdem {
namespace {

namespace fs = std::filesystem;

constexpr std::int64_t kFormat = 1;
// The seal lives in HDF5's user block, which the library skips; 512 bytes is its smallest size.
constexpr std::size_t kSealBytes = 512;
constexpr const char* kSealTitle = "fjdem checkpoint seal";

std::string system_message() { return std::strerror(errno); }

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

// A 64-bit FNV-1a over little-endian 8-byte words (the tail padded with zeros). Each word goes
// through a bijection of the running value, so any change confined to one word always changes
// the result.
class WordHash {
 public:
  void add(const unsigned char* bytes, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) {
      word_ |= static_cast<std::uint64_t>(bytes[i]) << (8 * filled_);
      if (++filled_ == 8) flush_word();
    }
  }
  std::uint64_t value() {
    if (filled_ > 0) flush_word();
    std::uint64_t h = h_;
    h ^= h >> 33;  // finaliser (splitmix64's), also a bijection
    h *= 0xff51afd7ed558ccdULL;
    h ^= h >> 33;
    return h;
  }

 private:
  void flush_word() {
    h_ = (h_ ^ word_) * 0x100000001b3ULL;
    word_ = 0;
    filled_ = 0;
  }
  std::uint64_t h_ = 0xcbf29ce484222325ULL, word_ = 0;
  int filled_ = 0;
};

// Size and hash of the bytes of `fd` after the seal.
std::pair<std::uint64_t, std::uint64_t> hash_after_seal(int fd, const std::string& path, bool reading) {
  std::vector<unsigned char> buffer(1 << 20);
  WordHash hash;
  std::uint64_t offset = kSealBytes;
  for (;;) {
    const ssize_t got = pread(fd, buffer.data(), buffer.size(), static_cast<off_t>(offset));
    if (got < 0) {
      const std::string what = "cannot read it back: " + system_message();
      if (reading) throw InputError("checkpoint \"" + path + "\": " + what);
      throw RuntimeError("checkpoint \"" + path + "\": " + what);
    }
    if (got == 0) break;
    hash.add(buffer.data(), static_cast<std::size_t>(got));
    offset += static_cast<std::uint64_t>(got);
  }
  return {offset, hash.value()};
}

std::string seal_text(std::uint64_t bytes, std::uint64_t hash) {
  char text[kSealBytes];
  std::snprintf(text, sizeof text, "%s\nformat %" PRId64 "\nbytes %" PRIu64 "\nhash %016" PRIx64 "\n", kSealTitle,
                kFormat, bytes, hash);
  return text;
}

void fsync_folder(const fs::path& file) {
  fs::path folder = file.parent_path();
  if (folder.empty()) folder = ".";
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;  // the rename happened; only its durability across a power cut is weaker
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

// ---- Sealing ---------------------------------------------------------------------------------

void seal_checkpoint(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR);
  if (fd < 0) throw RuntimeError("checkpoint \"" + path + "\": cannot open to seal: " + system_message());
  const auto [bytes, hash] = hash_after_seal(fd, path, false);
  std::string text = seal_text(bytes, hash);
  text.resize(kSealBytes, '\0');
  const bool ok = pwrite(fd, text.data(), text.size(), 0) == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
  const std::string error = ok ? "" : system_message();
  ::close(fd);
  if (!ok) throw RuntimeError("checkpoint \"" + path + "\": cannot write it: " + error);
}

namespace {

// Checks the seal of `path`; throws InputError saying what is wrong.
void verify_seal(const std::string& path) {
  auto fail = [&](const std::string& what) { throw InputError("checkpoint \"" + path + "\": " + what); };
  std::error_code ec;
  if (!fs::exists(path, ec)) fail("no such file");
  if (!fs::is_regular_file(path, ec)) fail("not a regular file");
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) fail("cannot open it: " + system_message());
  char head[kSealBytes + 1] = {};
  const ssize_t got = pread(fd, head, kSealBytes, 0);
  std::uint64_t bytes = 0, hash = 0;
  std::int64_t format = 0;
  char title[64] = {};
  const bool parsed = got == static_cast<ssize_t>(kSealBytes) &&
                      std::sscanf(head, "%63[^\n]\nformat %" SCNd64 "\nbytes %" SCNu64 "\nhash %" SCNx64, title,
                                  &format, &bytes, &hash) == 4 &&
                      std::string(title) == kSealTitle;
  if (!parsed) {
    ::close(fd);
    fail(got < static_cast<ssize_t>(kSealBytes)
             ? "only " + std::to_string(got < 0 ? 0 : got) + " bytes: truncated, or not an fjdem checkpoint"
             : "no fjdem checkpoint seal at its start: not a checkpoint, or its first bytes are damaged");
  }
  if (format != kFormat) {
    ::close(fd);
    fail("checkpoint format " + std::to_string(format) + ", this fjdem reads format " + std::to_string(kFormat));
  }
  std::pair<std::uint64_t, std::uint64_t> actual;
  try {
    actual = hash_after_seal(fd, path, true);
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
  if (actual.first < bytes)
    fail("truncated: it holds " + std::to_string(actual.first) + " bytes of the " + std::to_string(bytes) +
         " it was written with");
  if (actual.first > bytes)
    fail("it holds " + std::to_string(actual.first) + " bytes, but was written with " + std::to_string(bytes) +
         ": changed after it was written");
  if (actual.second != hash)
    fail("checksum mismatch: its bytes differ from those written (the file is damaged)");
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
  value("format", kFormat);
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
  if (integer("format") != kFormat) fail("not checkpoint format " + std::to_string(kFormat));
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

// ---- Paths -----------------------------------------------------------------------------------

std::string default_checkpoint_path(const std::string& output_path) {
  fs::path p(output_path);
  p.replace_extension(".ckpt.h5");
  return p.string();
}

// ---- Signals ---------------------------------------------------------------------------------

namespace {

volatile std::sig_atomic_t g_stop_signal = 0;
struct sigaction g_previous_int, g_previous_term;

extern "C" void on_stop_signal(int signal_number) {
  if (g_stop_signal == signal_number) {
    // Asked twice: stop at once (the default action of the signal).
    struct sigaction fallback {};
    fallback.sa_handler = SIG_DFL;
    sigemptyset(&fallback.sa_mask);
    sigaction(signal_number, &fallback, nullptr);
    raise(signal_number);
    return;
  }
  g_stop_signal = signal_number;
}

}  // namespace

StopSignals::StopSignals() {
  g_stop_signal = 0;
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // a write() under way when the signal comes completes
  sigaction(SIGINT, &action, &g_previous_int);
  sigaction(SIGTERM, &action, &g_previous_term);
}

StopSignals::~StopSignals() {
  sigaction(SIGINT, &g_previous_int, nullptr);
  sigaction(SIGTERM, &g_previous_term, nullptr);
}

int stop_signal() { return g_stop_signal; }

// ---- Writable files --------------------------------------------------------------------------

void check_writable(const std::string& key, const std::string& path, std::uint64_t bytes_needed) {
  const std::string head = key + " = \"" + path + "\": ";
  if (path.empty()) throw InputError(key + ": the file name is empty");
  fs::path folder = fs::path(path).parent_path();
  if (folder.empty()) folder = ".";
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    throw InputError(head + "the folder \"" + folder.string() + "\" " +
                     (fs::exists(folder, ec) ? "is not a folder" : "does not exist"));
  }
  if (fs::is_directory(path, ec)) throw InputError(head + "is a folder");
  // Permissions alone do not tell (root, read-only mounts, quotas): create a file there.
  const fs::path probe = folder / (".fjdem-probe-" + std::to_string(getpid()));
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) {
    throw InputError(head + "cannot create a file in the folder \"" + folder.string() + "\": " + system_message());
  }
  const bool wrote = ::write(fd, "x", 1) == 1;
  const std::string error = wrote ? "" : system_message();
  ::close(fd);
  ::unlink(probe.c_str());
  if (!wrote) throw InputError(head + "cannot write in the folder \"" + folder.string() + "\": " + error);
  if (fs::exists(path, ec) && ::access(path.c_str(), W_OK) != 0)
    throw InputError(head + "the file exists and is not writable: " + system_message());
  struct statvfs space {};
  if (statvfs(folder.c_str(), &space) == 0) {
    const std::uint64_t free_bytes = static_cast<std::uint64_t>(space.f_bavail) * space.f_frsize;
    if (free_bytes < bytes_needed) {
      char text[160];
      std::snprintf(text, sizeof text, "the run needs about %.1f MB there, but only %.1f MB are free",
                    bytes_needed / 1e6, free_bytes / 1e6);
      throw InputError(head + text);
    }
  }
}

}  // namespace fjdem
