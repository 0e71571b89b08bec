// Time per phase of the time loop, through Kokkos's profiling hooks: every kernel and deep_copy
// is fenced on both ends and its time added to the phase its label belongs to. The fences cost
// throughput, so the benchmark measures rates without the timer and splits time with it.
// Inside a profiling region (core/profiling.hpp: membrane, output, recording AE events) the
// whole time, host work and kernels alike, goes to the region's phase; a nested region's time to
// its own.
#pragma once
#include <Kokkos_Core.hpp>
#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/profiling.hpp"

namespace fjdem::bench {

// The phase of a kernel label or region name (as kernels/, core/ and core/profiling.hpp name them).
inline std::string phase_of(const std::string& label) {
  static const std::vector<std::pair<std::string, std::vector<std::string>>> table = {
      {"contacts", {"flat_joint_contacts", "linear_contacts"}},
      {"gather", {"gather_contact_forces"}},
      {"walls", {"wall_forces", "wall_block_sums", "wall_block_total"}},
      {"integrate", {"half_kick", "gravity_power", "energy_tally"}},
      {"neighbour search",
       {"max_excursion", "box_lo", "box_hi", "max_radius", "bin_particles", "exclusive_scan", "fill_cells",
        "count_pairs", "fill_pairs", "sort_rows", "pair_first", "match_previous", "degree", "fill_gather",
        "shear_force", "fj_"}},
      {"checks", {"fault_scan", "escaped", "critical_time_step", "joint_counts", "bonded_elements"}},
      {"acoustic emission", {"ae_", kAeRegion}},
      {"membrane", {"membrane_", kMembraneRegion}},
      {"output", {kOutputRegion}},
      {"allocation", {"Kokkos::View::initialization", "Kokkos::View::destruction", "Kokkos::ViewFill"}},
  };
  for (const auto& [phase, prefixes] : table)
    for (const auto& prefix : prefixes)
      if (label.compare(0, prefix.size(), prefix) == 0) return phase;
  return "other kernels";
}

class PhaseTimer {
 public:
  using Clock = std::chrono::steady_clock;

  // Installs the hooks; only one timer may be active at a time.
  void start() {
    active() = this;
    namespace T = Kokkos::Tools::Experimental;
    T::set_begin_parallel_for_callback(&begin_kernel);
    T::set_begin_parallel_reduce_callback(&begin_kernel);
    T::set_begin_parallel_scan_callback(&begin_kernel);
    T::set_end_parallel_for_callback(&end_kernel);
    T::set_end_parallel_reduce_callback(&end_kernel);
    T::set_end_parallel_scan_callback(&end_kernel);
    T::set_begin_deep_copy_callback(&begin_copy);
    T::set_end_deep_copy_callback(&end_copy);
    T::set_push_region_callback(&push_region);
    T::set_pop_region_callback(&pop_region);
    Kokkos::fence();
    started_ = Clock::now();
  }
  void stop() {
    Kokkos::fence();
    wall_seconds_ = std::chrono::duration<double>(Clock::now() - started_).count();
    namespace T = Kokkos::Tools::Experimental;
    T::set_begin_parallel_for_callback(nullptr);
    T::set_begin_parallel_reduce_callback(nullptr);
    T::set_begin_parallel_scan_callback(nullptr);
    T::set_end_parallel_for_callback(nullptr);
    T::set_end_parallel_reduce_callback(nullptr);
    T::set_end_parallel_scan_callback(nullptr);
    T::set_begin_deep_copy_callback(nullptr);
    T::set_end_deep_copy_callback(nullptr);
    T::set_push_region_callback(nullptr);
    T::set_pop_region_callback(nullptr);
    active() = nullptr;
  }

  double wall_seconds() const { return wall_seconds_; }
  // Seconds per phase; "host and launch" is the wall time outside every kernel and copy.
  std::map<std::string, double> phases() const {
    std::map<std::string, double> out;
    double inside = 0.0;
    for (const auto& [label, seconds] : kernels_) {
      out[phase_of(label)] += seconds;
      inside += seconds;
    }
    out["host-device copies"] += copy_seconds_;
    inside += copy_seconds_;
    for (const auto& [name, seconds] : region_seconds_) {
      out[phase_of(name)] += seconds;
      inside += seconds;
    }
    out["host and launch"] = wall_seconds_ - inside;
    return out;
  }
  const std::map<std::string, double>& kernels() const { return kernels_; }
  double seconds_of(const std::string& label) const {
    const auto it = kernels_.find(label);
    return it == kernels_.end() ? 0.0 : it->second;
  }

 private:
  static PhaseTimer*& active() {
    static PhaseTimer* timer = nullptr;
    return timer;
  }
  // Kernels run one after the other, so the open one is always the last. A kernel inside a
  // deep_copy (a fill) is counted with the copy.
  static void begin_kernel(const char* name, uint32_t, uint64_t* id) {
    PhaseTimer* t = active();
    Kokkos::fence();  // what ran before is not this kernel's time
    *id = t->open_.size();
    t->open_.push_back({name, Clock::now()});
  }
  static void end_kernel(uint64_t id) {
    PhaseTimer* t = active();
    Kokkos::fence();  // a device kernel has only been launched when this is called
    const auto& k = t->open_[id];
    if (!t->in_copy_ && t->regions_.empty())
      t->kernels_[k.first] += std::chrono::duration<double>(Clock::now() - k.second).count();
    if (id + 1 == t->open_.size()) t->open_.pop_back();
  }
  static void begin_copy(Kokkos_Profiling_SpaceHandle, const char*, const void*, Kokkos_Profiling_SpaceHandle,
                         const char*, const void*, uint64_t) {
    Kokkos::fence();
    active()->in_copy_ = true;
    active()->copy_started_ = Clock::now();
  }
  static void end_copy() {
    Kokkos::fence();
    PhaseTimer* t = active();
    if (t->regions_.empty()) t->copy_seconds_ += std::chrono::duration<double>(Clock::now() - t->copy_started_).count();
    t->in_copy_ = false;
  }
  // The open region's clock stops while a nested one runs.
  static void push_region(const char* name) {
    Kokkos::fence();
    PhaseTimer* t = active();
    const auto now = Clock::now();
    if (!t->regions_.empty()) t->charge_open_region(now);
    t->regions_.push_back({name, now});
  }
  static void pop_region() {
    Kokkos::fence();
    PhaseTimer* t = active();
    if (t->regions_.empty()) return;
    const auto now = Clock::now();
    t->charge_open_region(now);
    t->regions_.pop_back();
    if (!t->regions_.empty()) t->regions_.back().second = now;
  }
  void charge_open_region(Clock::time_point now) {
    auto& [name, since] = regions_.back();
    region_seconds_[name] += std::chrono::duration<double>(now - since).count();
  }

  std::vector<std::pair<std::string, Clock::time_point>> open_;
  std::map<std::string, double> kernels_;  // outside regions
  std::vector<std::pair<std::string, Clock::time_point>> regions_;  // open regions, innermost last, and since when they count
  std::map<std::string, double> region_seconds_;
  Clock::time_point started_, copy_started_;
  double copy_seconds_ = 0.0, wall_seconds_ = 0.0;
  bool in_copy_ = false;
};

}  // namespace fjdem::bench
