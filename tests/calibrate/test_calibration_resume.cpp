// A calibration stopped part-way goes on with `fjdem calibrate --resume`: the runs that finished
// are read again, the run under way restarts from its checkpoint, and the solver takes the same
// path, so the log and the fragment are the uninterrupted calibration's (docs/calibration.md,
// Stopping and resuming). Driven through the fjdem binary, as a batch system would stop it.
#include <catch2/catch.hpp>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/support.hpp"

namespace fs = std::filesystem;
using fjdem::testing::run_command;

namespace {

std::string read_text(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Three UCS runs of the small bonded specimen (under a second each): E* and sigma_t fitted to
// UCS and E within 1 %, which the Broyden steps reach at the third run. Each run checkpoints
// every 1000 steps, so a run under way has a checkpoint to restart from.
void write_targets_file(const fs::path& dir, const std::string& sample_interval) {
  std::ofstream(dir / "targets.toml")
      << "scene = \"" << FJDEM_SOURCE_DIR << "/scenes/tests/small_bonded_2d.toml\"\n"
      << "set = [\"output.sample_interval=" << sample_interval << "\", \"checkpoint.interval_steps=1000\"]\n"
      << "[targets]\nucs = 6.5e6\nmodulus = 950e6\ntolerance = 0.01\n"
      << "[[free]]\nkey = \"material.effective_modulus\"\nmin = 5e8\nmax = 1e10\n"
      << "[[free]]\nkey = \"flat_joint.tensile_strength\"\nmin = 1e6\nmax = 1e9\n"
      << "[budget]\nruns = 4\n[method]\nfull_iterations = 4\njobs = 1\n"
      << "[output]\nprefix = \"" << (dir / "cal").string() << "\"\n";
}

// A fresh folder with the targets file.
fs::path write_targets(const std::string& folder) {
  const fs::path dir = fjdem::testing::scratch(folder);
  fs::remove_all(dir);
  fs::create_directories(dir);
  write_targets_file(dir, "100");
  return dir;
}

std::string calibrate_command(const fs::path& dir, const std::string& flags = "") {
  return std::string(FJDEM_BINARY) + " calibrate " + (dir / "targets.toml").string() + " --quiet " + flags;
}

// The log without its seconds column (wall time is the one thing a resume may change).
std::vector<std::string> log_without_seconds(const fs::path& dir) {
  std::ifstream in(dir / "cal_log.csv");
  std::vector<std::string> rows;
  std::string line;
  int seconds_column = -1;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream row(line);
    for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
    if (seconds_column < 0)
      for (std::size_t k = 0; k < cells.size(); ++k)
        if (cells[k] == "seconds") seconds_column = static_cast<int>(k);
    REQUIRE(seconds_column >= 0);
    cells.erase(cells.begin() + seconds_column);
    std::string joined;
    for (const auto& c : cells) joined += c + ",";
    rows.push_back(joined);
  }
  return rows;
}

// The fragment without the lines that give the minutes taken and the folder it was written to.
std::string fragment_body(const fs::path& dir) {
  std::ifstream in(dir / "cal_fragment.toml");
  std::string body, line;
  while (std::getline(in, line))
    if (line.rfind("# Calibrated by", 0) != 0 && line.rfind("# Use:", 0) != 0) body += line + "\n";
  return body;
}

// fjdem calibrate in the background; exec'd, so that the pid is calibrate's own.
pid_t start_calibrate(const fs::path& dir) {
  const std::string command = "exec " + calibrate_command(dir) + " > " + (dir / "calibrate.out").string() + " 2>&1";
  const pid_t pid = fork();
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

bool wait_until(const std::function<bool()>& done, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

std::map<std::string, fs::file_time_type> run_files(const fs::path& dir) {
  std::map<std::string, fs::file_time_type> files;
  for (const auto& e : fs::directory_iterator(dir / "cal_runs"))
    if (e.path().extension() == ".h5" && e.path().string().find(".ckpt.") == std::string::npos) files[e.path().filename().string()] = fs::last_write_time(e.path());
  return files;
}

struct Uninterrupted {
  std::vector<std::string> log;
  std::string fragment;
};

const Uninterrupted& uninterrupted() {
  static const Uninterrupted result = [] {
    const fs::path dir = write_targets("calibration_whole");
    const auto r = run_command(calibrate_command(dir));
    INFO(r.output);
    REQUIRE(r.code == 0);
    return Uninterrupted{log_without_seconds(dir), fragment_body(dir)};
  }();
  return result;
}

}  // namespace

TEST_CASE("a calibration stopped by SIGTERM in its second run resumes to the uninterrupted log and fragment",
          "[calibration][cli]") {
  const auto& whole = uninterrupted();
  REQUIRE(whole.log.size() == 4);  // the header and three evaluations

  const fs::path dir = write_targets("calibration_stopped");
  const pid_t pid = start_calibrate(dir);
  // The second run's first checkpoint: the run is under way and has something to restart from.
  REQUIRE(wait_until([&] { return fs::exists(dir / "cal_runs/it02_full_ucs.ckpt.h5"); }, 120));
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  const std::string stopped = read_text(dir / "calibrate.out");
  INFO(stopped);
  REQUIRE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 0) WARN("the calibration finished before the signal came; nothing was resumed");
  if (WEXITSTATUS(status) != 0) {
    CHECK(WEXITSTATUS(status) == 143);
    CHECK(stopped.find("stopped by SIGTERM") != std::string::npos);
    CHECK(stopped.find("--resume") != std::string::npos);
    CHECK_FALSE(fs::exists(dir / "cal_runs/it02_full_ucs.h5.done"));
  }

  const auto resumed = run_command(calibrate_command(dir, "--resume"));
  INFO(resumed.output);
  REQUIRE(resumed.code == 0);
  CHECK(log_without_seconds(dir) == whole.log);
  CHECK(fragment_body(dir) == whole.fragment);
  if (WEXITSTATUS(status) == 143)
    CHECK(read_text(dir / "cal_runs/it02_full_ucs.log").find("restarted from step") != std::string::npos);

  // A finished calibration resumed again runs nothing: no run's file is written.
  const auto before = run_files(dir);
  REQUIRE(run_command(calibrate_command(dir, "--resume")).code == 0);
  CHECK(run_files(dir) == before);
  CHECK(log_without_seconds(dir) == whole.log);
}

TEST_CASE("a calibration killed with SIGKILL stops its run at a checkpoint, and --resume finishes it the same",
          "[calibration][cli]") {
  const auto& whole = uninterrupted();
  const fs::path dir = write_targets("calibration_killed");
  const pid_t pid = start_calibrate(dir);
  REQUIRE(wait_until([&] { return fs::exists(dir / "cal_runs/it02_full_ucs.ckpt.h5"); }, 120));
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  // The orphaned run gets SIGTERM when its parent dies, checkpoints and stops (or had finished).
  const fs::path run_log = dir / "cal_runs/it02_full_ucs.log";
  CHECK(wait_until([&] {
    const std::string text = read_text(run_log);
    return text.find("stopped by SIGTERM") != std::string::npos || text.find("wall-clock time") != std::string::npos;
  }, 60));

  const auto resumed = run_command(calibrate_command(dir, "--resume"));
  INFO(resumed.output);
  REQUIRE(resumed.code == 0);
  CHECK(log_without_seconds(dir) == whole.log);
  CHECK(fragment_body(dir) == whole.fragment);
}

TEST_CASE("a changed targets file runs everything again on resume: a finished run is reused only for the same arguments",
          "[calibration][cli]") {
  const fs::path dir = write_targets("calibration_changed");
  REQUIRE(run_command(calibrate_command(dir)).code == 0);
  const auto first = run_files(dir);
  REQUIRE(first.size() == 4);  // the packed specimen and three runs
  write_targets_file(dir, "50");  // another sample interval: every pack and run has other arguments
  const auto r = run_command(calibrate_command(dir, "--resume"));
  INFO(r.output);
  REQUIRE(r.code == 0);
  for (const auto& [name, time] : run_files(dir)) CHECK(time > first.at(name));
}
