// The child processes of `fjdem calibrate`: each laboratory run (and each packing) is an
// `fjdem` process of its own, its output in a log file, run a given number at a time. A job that
// ends well leaves a marker beside its output (OUTPUT.done: its arguments), so that a calibration
// stopped part-way goes on with `--resume` and runs again only what did not finish; a run that a
// signal stopped goes on from its checkpoint (docs/calibration.md, Stopping and resuming).
#pragma once
#include <functional>
#include <string>
#include <vector>

namespace fjdem::detail {

// One child process: EXECUTABLE ARGS, with OMP_NUM_THREADS = threads.
struct Job {
  std::vector<std::string> args;  // after the executable
  std::string output;             // its HDF5 file (the run's output, or the packed specimen)
  std::string log;                // its stdout and stderr
  std::string checkpoint;         // runs: the checkpoint it writes ("" = none), restarted from on resume
  int threads = 1;
  int exit_code = -1;
  bool reused = false;            // resume: finished before with the same arguments, not run again
};

// Runs the jobs, `parallel` at a time; `status` is called about once a second while they run.
// resume: a job whose marker holds its arguments is not run again (exit code 0), and one with a
// checkpoint restarts from it. SIGINT or SIGTERM to this process (StopSignals must be alive) is
// passed on to the running jobs, which checkpoint and stop; run_jobs then throws Interrupted.
void run_jobs(std::vector<Job>& jobs, const std::string& executable, int parallel, bool resume,
              const std::function<void(int running, int done)>& status);

// Whether the job finished before with exactly these arguments (its marker says so).
bool finished_before(const Job& job);

// The fjdem binary of this process, which the runs use unless told otherwise.
std::string self_executable();

}  // namespace fjdem::detail
