// The child processes of `fjdem calibrate`: each laboratory run (and each packing) is an
// `fjdem` process of its own, its output in a log file, run a given number at a time.
#pragma once
#include <functional>
#include <string>
#include <vector>

namespace fjdem::detail {

// One child process: EXECUTABLE ARGS, with OMP_NUM_THREADS = threads.
struct Job {
  std::vector<std::string> args;  // after the executable
  std::string output;             // its HDF5 file (runs)
  std::string log;                // its stdout and stderr
  int threads = 1;
  int exit_code = -1;
};

// Runs the jobs, `parallel` at a time; `status` is called about once a second while they run.
void run_jobs(std::vector<Job>& jobs, const std::string& executable, int parallel,
              const std::function<void(int running, int done)>& status);

// The fjdem binary of this process, which the runs use unless told otherwise.
std::string self_executable();

}  // namespace fjdem::detail
