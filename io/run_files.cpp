// The files and signals of a run (io/checkpoint.hpp): where its checkpoint goes by default, the
// SIGINT/SIGTERM flag the time loops poll, and the check that its files can be written.
#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "core/errors.hpp"
#include "io/checkpoint.hpp"
#include "io/checkpoint_detail.hpp"

namespace fjdem {

using detail::system_message;

namespace {

namespace fs = std::filesystem;

}  // namespace

// ---- Paths -----------------------------------------------------------------------------------

std::string default_checkpoint_path(const std::string& output_path) {
  fs::path p(output_path);
  p.replace_extension(".ckpt.h5");
  return p.string();
}

std::string output_copy_path(const std::string& checkpoint_path) {
  std::string stem = checkpoint_path;
  if (stem.size() > 3 && stem.compare(stem.size() - 3, 3, ".h5") == 0) stem.resize(stem.size() - 3);
  return stem + ".output.h5";
}

void durable_copy(const std::string& from, const std::string& to) {
  const std::string temporary = to + ".tmp";
  auto fail = [&](const std::string& what) {
    const std::string message = "cannot copy \"" + from + "\" to \"" + to + "\": " + what + ": " + system_message();
    ::unlink(temporary.c_str());
    throw RuntimeError(message);
  };
  const int in = ::open(from.c_str(), O_RDONLY);
  if (in < 0) fail("cannot open the original");
  const int out = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (out < 0) {
    ::close(in);
    fail("cannot create the copy");
  }
  std::vector<char> buffer(1 << 20);
  bool ok = true;
  for (ssize_t n; ok && (n = ::read(in, buffer.data(), buffer.size())) != 0;) {
    ok = n > 0;
    for (ssize_t done = 0; ok && done < n;) {
      const ssize_t written = ::write(out, buffer.data() + done, static_cast<size_t>(n - done));
      ok = written > 0;
      done += written;
    }
  }
  ::close(in);
  ok = ok && ::fsync(out) == 0;
  ok = ::close(out) == 0 && ok;
  if (!ok) fail("the copy failed");
  if (std::rename(temporary.c_str(), to.c_str()) != 0) fail("cannot rename the copy into place");
  detail::fsync_folder(to);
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
