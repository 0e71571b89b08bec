#include "calibrate/jobs.hpp"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "core/errors.hpp"
#include "io/signals.hpp"

namespace fjdem::detail {

namespace fs = std::filesystem;

namespace {

constexpr int kRestartFailed = -2;  // Job::exit_code of a restart that is to run from the start

// restart: the run goes on from its checkpoint, so its log goes on too (appended, not emptied).
pid_t spawn(const std::string& executable, const Job& job, const std::vector<std::string>& args, bool restart) {
  std::vector<std::string> words = {executable};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  const std::string threads = std::to_string(job.threads);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw RuntimeError("calibrate: cannot start a run (fork failed)");
  if (pid == 0) {
    // A process group of its own: Ctrl-C reaches the runs once, through calibrate, not twice
    // (a second SIGINT would stop a run before its checkpoint). If calibrate dies (kill -9),
    // the run gets SIGTERM and checkpoints, instead of running on beside a resumed calibration.
    setpgid(0, 0);
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(143);
    const int fd = open(job.log.c_str(), O_WRONLY | O_CREAT | (restart ? O_APPEND : O_TRUNC), 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
      close(fd);
    }
    setenv("OMP_NUM_THREADS", threads.c_str(), 1);
    execv(executable.c_str(), argv.data());
    _exit(127);
  }
  return pid;
}

// The marker of a job that ended well: its arguments, one a line.
std::string marker_path(const Job& job) { return job.output + ".done"; }

std::string marker_text(const Job& job) {
  std::ostringstream text;
  text << "fjdem calibrate: finished with exit code 0; arguments:\n";
  for (const auto& a : job.args) text << a << '\n';
  return text.str();
}

// Written whole or not at all: to a temporary file, then renamed over the marker.
void write_marker(const Job& job) {
  const std::string path = marker_path(job), tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << marker_text(job);
    if (!out.flush()) throw RuntimeError("calibrate: cannot write " + tmp);
  }
  fs::rename(tmp, path);
}

}  // namespace

bool finished_before(const Job& job) {
  std::ifstream in(marker_path(job));
  if (!in || !fs::exists(job.output)) return false;
  std::stringstream text;
  text << in.rdbuf();
  return text.str() == marker_text(job);
}

void run_jobs(std::vector<Job>& jobs, const std::string& executable, int parallel, bool resume,
              const std::function<void(int running, int done)>& status) {
  struct Running {
    std::size_t job;
    bool restarted;  // from its checkpoint
  };
  std::map<pid_t, Running> running;
  std::size_t next = 0, done = 0;
  std::vector<std::size_t> again;  // restarts that failed: run from the start
  int forwarded = 0;
  auto last_status = std::chrono::steady_clock::now();
  while (done < jobs.size()) {
    const int signal_number = stop_signal();
    if (signal_number != 0 && forwarded == 0) {
      for (const auto& [pid, r] : running) kill(pid, signal_number);
      forwarded = signal_number;
    }
    while (forwarded == 0 && static_cast<int>(running.size()) < parallel && (next < jobs.size() || !again.empty())) {
      std::size_t k;
      if (!again.empty()) {
        k = again.back();
        again.pop_back();
      } else {
        k = next++;
      }
      Job& job = jobs[k];
      job.reused = resume && finished_before(job);
      if (job.reused) {
        job.exit_code = 0;
        ++done;
        continue;
      }
      std::vector<std::string> args = job.args;
      const bool restart = resume && job.exit_code != kRestartFailed && !job.checkpoint.empty() &&
                           fs::exists(job.checkpoint);
      if (restart) args.insert(args.end(), {"--restart", job.checkpoint});
      running[spawn(executable, job, args, restart)] = {k, restart};
    }
    if (running.empty()) {
      if (forwarded != 0) break;
      continue;
    }
    int wstatus = 0;
    const pid_t pid = waitpid(-1, &wstatus, WNOHANG);
    if (pid > 0 && running.count(pid)) {
      const Running r = running[pid];
      running.erase(pid);
      Job& job = jobs[r.job];
      job.exit_code = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : 128 + (WIFSIGNALED(wstatus) ? WTERMSIG(wstatus) : 0);
      const bool stopped = job.exit_code == 130 || job.exit_code == 143;
      if (r.restarted && job.exit_code != 0 && !stopped && forwarded == 0) {
        // The checkpoint did not fit (another binary or scene wrote it): from the start.
        job.exit_code = kRestartFailed;
        again.push_back(r.job);
        continue;
      }
      if (job.exit_code == 0) write_marker(job);
      ++done;
      continue;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    const auto now = std::chrono::steady_clock::now();
    if (status && now - last_status > std::chrono::seconds(1)) {
      status(static_cast<int>(running.size()), static_cast<int>(done));
      last_status = now;
    }
  }
  if (forwarded != 0)
    throw Interrupted(std::string("calibrate: stopped by ") + (forwarded == SIGINT ? "SIGINT" : "SIGTERM") +
                          "; the runs under way wrote their checkpoints",
                      forwarded);
}

std::string self_executable() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw RuntimeError("calibrate: cannot find the fjdem executable (/proc/self/exe)");
  return p.string();
}

}  // namespace fjdem::detail
