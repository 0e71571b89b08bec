// SIGINT and SIGTERM as a request to stop at the next step boundary after a checkpoint (a batch
// system's wall-time warning, Ctrl-C), for runs and for calibrations (docs/checkpoint.md).
// Defined in io/run_files.cpp; host only, no Kokkos, so that calibrate/ can use it.
#pragma once
#include <stdexcept>
#include <string>

namespace fjdem {

// SIGINT and SIGTERM only set a flag while this object lives (async-signal-safe); the time loops
// poll stop_signal() every step, write a checkpoint and stop. A second signal of the same kind
// ends the process at once.
class StopSignals {
 public:
  StopSignals();
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
};

// The signal that asked the run to stop (SIGINT, SIGTERM), or 0.
int stop_signal();

// A run stopped by a signal after writing its checkpoint. The command line exits with
// 128 + signal (130 for SIGINT, 143 for SIGTERM).
struct Interrupted : std::runtime_error {
  Interrupted(const std::string& what, int signal_number) : std::runtime_error(what), signal(signal_number) {}
  int signal;
};

}  // namespace fjdem
