#include "lab/progress.hpp"

#include <unistd.h>

#include <cstdio>

namespace fjdem {

Progress::Progress(bool enabled, double interval_seconds)
    : enabled_(enabled && isatty(STDERR_FILENO)), interval_(interval_seconds) {}

void Progress::begin(const std::string& stage, long total_steps) {
  stage_ = stage;
  total_ = total_steps;
  started_ = false;
  begin_time_ = last_print_ = Clock::now();
}

void Progress::update(long step, double simulated_time) {
  if (!enabled_) return;
  const auto now = Clock::now();
  if (!started_) {
    started_ = true;
    first_step_ = step;
    begin_time_ = now;
    return;
  }
  if (std::chrono::duration<double>(now - last_print_).count() < interval_) return;
  last_print_ = now;
  const double elapsed = std::chrono::duration<double>(now - begin_time_).count();
  const double rate = elapsed > 0 ? (step - first_step_) / elapsed : 0.0;
  const double eta = rate > 0 && total_ > step ? (total_ - step) / rate : 0.0;
  std::fprintf(stderr, "\r\033[K%s  step %ld/%ld  t = %.4e s  %.0f steps/s  ETA %.0f s", stage_.c_str(), step,
               total_, simulated_time, rate, eta);
  std::fflush(stderr);
}

void Progress::end() {
  if (!enabled_) return;
  std::fprintf(stderr, "\r\033[K");
  std::fflush(stderr);
}

}  // namespace fjdem
