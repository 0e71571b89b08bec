// What the sources of io/checkpoint.hpp share (io/checkpoint.cpp: writer and reader,
// io/checkpoint_seal.cpp: the seal, io/run_files.cpp: signals and file checks). Private to io/.
#pragma once
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>

namespace fjdem {
namespace detail {

// The format a checkpoint is written in: in its seal and in its /format attribute. 2: the
// acoustic-emission store saves the event slots in use, not all of event_capacity.
constexpr std::int64_t kCheckpointFormat = 2;
// The seal lives in HDF5's user block, which the library skips; 512 bytes is its smallest size.
constexpr std::size_t kSealBytes = 512;

inline std::string system_message() { return std::strerror(errno); }

// Checks the seal of `path` before HDF5 opens it; throws InputError saying what is wrong.
void verify_seal(const std::string& path);

// Makes a rename in the folder of `file` durable.
void fsync_folder(const std::filesystem::path& file);

}  // namespace detail
}  // namespace fjdem
