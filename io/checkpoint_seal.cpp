// The seal of a checkpoint (docs/checkpoint.md): its size and a checksum of its bytes, written
// into the HDF5 user block at its start and checked before HDF5 opens the file; and the fsyncs
// that make a committed checkpoint durable.
#include <fcntl.h>
#include <unistd.h>

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <utility>
#include <vector>

#include "core/errors.hpp"
#include "io/checkpoint.hpp"
#include "io/checkpoint_detail.hpp"

namespace fjdem {

using detail::kCheckpointFormat;
using detail::kSealBytes;
using detail::system_message;

namespace {

namespace fs = std::filesystem;

constexpr const char* kSealTitle = "fjdem checkpoint seal";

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
                kCheckpointFormat, bytes, hash);
  return text;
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

namespace detail {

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
  if (format != kCheckpointFormat) {
    ::close(fd);
    fail("checkpoint format " + std::to_string(format) + ", this fjdem reads format " +
         std::to_string(kCheckpointFormat));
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

void fsync_folder(const fs::path& file) {
  fs::path folder = file.parent_path();
  if (folder.empty()) folder = ".";
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;  // the rename happened; only its durability across a power cut is weaker
  ::fsync(fd);
  ::close(fd);
}

}  // namespace detail
}  // namespace fjdem
