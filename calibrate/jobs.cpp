#include "calibrate/jobs.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <thread>

#include "core/errors.hpp"

namespace fjdem::detail {

namespace fs = std::filesystem;

namespace {

pid_t spawn(const std::string& executable, const Job& job) {
  std::vector<std::string> words = {executable};
  words.insert(words.end(), job.args.begin(), job.args.end());
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  const std::string threads = std::to_string(job.threads);
  const pid_t pid = fork();
  if (pid < 0) throw RuntimeError("calibrate: cannot start a run (fork failed)");
  if (pid == 0) {
    const int fd = open(job.log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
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

}  // namespace

void run_jobs(std::vector<Job>& jobs, const std::string& executable, int parallel,
              const std::function<void(int running, int done)>& status) {
  std::map<pid_t, std::size_t> running;
  std::size_t next = 0, done = 0;
  auto last_status = std::chrono::steady_clock::now();
  while (done < jobs.size()) {
    while (static_cast<int>(running.size()) < parallel && next < jobs.size()) {
      running[spawn(executable, jobs[next])] = next;
      ++next;
    }
    int wstatus = 0;
    const pid_t pid = waitpid(-1, &wstatus, WNOHANG);
    if (pid > 0 && running.count(pid)) {
      Job& job = jobs[running[pid]];
      job.exit_code = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : 128 + (WIFSIGNALED(wstatus) ? WTERMSIG(wstatus) : 0);
      running.erase(pid);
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
}

std::string self_executable() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw RuntimeError("calibrate: cannot find the fjdem executable (/proc/self/exe)");
  return p.string();
}

}  // namespace fjdem::detail
