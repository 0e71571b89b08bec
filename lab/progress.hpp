// One updating progress line on a terminal: stage, step, simulated time, steps/s, ETA.
// Silent when stderr is not a terminal or when quiet.
#pragma once
#include <chrono>
#include <string>

namespace fjdem {

class Progress {
 public:
  Progress(bool enabled, double interval_seconds);
  // Starts a stage of at most total_steps steps (ETA is for the stage's upper bound).
  void begin(const std::string& stage, long total_steps);
  void update(long step, double simulated_time);
  // Clears the line.
  void end();
  bool enabled() const { return enabled_; }

 private:
  using Clock = std::chrono::steady_clock;
  bool enabled_;
  double interval_;
  std::string stage_;
  long total_ = 0;
  long first_step_ = 0;
  bool started_ = false;
  Clock::time_point begin_time_, last_print_;
};

}  // namespace fjdem
