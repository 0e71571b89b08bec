// The step report and the fault checks (core/simulation.hpp, docs/checkpoint.md, Faults). A step
// copies one small struct to the host, after its drift: the excursion that decides a rebuild, the
// loads of the last force evaluation, and what the fault check launched at the end of the step
// before found. The check's reductions and the rows of the particles it names stay on the device
// until then, so a check costs no read-back of its own and reports the state it scanned.
#include "core/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/errors.hpp"
#include "core/transfer.hpp"
#include "kernels/integrate.hpp"

namespace fjdem {

namespace {

// What a fault scan checks, per particle in this order; the first failing one is reported.
enum FaultQuantity : int { kFaultX, kFaultV, kFaultOmega, kFaultForce, kFaultMoment, kFaultEscaped };

const char* fault_quantity_name(int q) {
  static const char* names[] = {"position x", "velocity v", "angular velocity omega", "force", "moment"};
  return names[q];
}

std::string components(const double* row, int count, const char* unit) {
  std::ostringstream o;
  o.precision(6);
  o << "(";
  for (int k = 0; k < count; ++k) o << (k ? ", " : "") << row[k];
  o << ") " << unit;
  return o.str();
}

using Fastest = Kokkos::MaxLoc<double, int, Kokkos::View<double>::memory_space>;
using DeviceMin = Kokkos::Min<long, Kokkos::View<double>::memory_space>;

}  // namespace

template <int Dim>
void Simulation<Dim>::assemble_report(bool gravity) const {
  auto report = report_; auto excursion = sums_.excursion; auto power = sums_.gravity_power;
  auto wall_sums = tallies_.wall_sums;
  Kokkos::parallel_for("step_report", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    StepReport<Dim>& r = report();
    r.excursion = excursion();
    r.gravity_power = gravity ? power() : 0.0;
    for (int j = 0; j < kMaxWalls * WallColumn<Dim>::kCount; ++j) r.wall_sums[j] = wall_sums(j);
  });
}

template <int Dim>
void Simulation<Dim>::read_report() const {
  copy_to_host(report_host_, report_);  // the one copy to the host of a step
  if (!check_pending_) return;
  check_pending_ = false;
  judge_checks(report_host_, check_kinetic_, check_balance_);
}

template <int Dim>
void Simulation<Dim>::settle_checks() const {
  if (check_pending_) read_report();
}

template <int Dim>
void Simulation<Dim>::check_state() const {
  launch_checks(false);
  read_report();
}

template <int Dim>
void Simulation<Dim>::launch_checks(bool energy_balance) const {
  bool bounded = false;
  Vec<Dim> lo, hi;  // plain vectors in the kernel (no std::array on a device)
  for (int k = 0; k < Dim; ++k) {
    lo[k] = config_.bounds_lo[k];
    hi[k] = config_.bounds_hi[k];
    bounded |= hi[k] > lo[k];
  }
  auto x = particles_.x; auto v = particles_.v; auto omega = particles_.omega;
  auto force = particles_.force; auto moment = particles_.moment;
  // The smallest quantity * particles + particle that fails: the same report on every backend,
  // and a NaN position (where a NaN force lands one step later) before the NaN forces it spreads.
  const long n = particles_.count;
  Kokkos::parallel_reduce("fault_scan", particles_.count, KOKKOS_LAMBDA(int i, long& m) {
    int q = -1;
    for (int k = 0; k < Dim && q < 0; ++k) if (!compat::isfinite(x(i, k))) q = kFaultX;
    for (int k = 0; k < Dim && q < 0; ++k) if (!compat::isfinite(v(i, k))) q = kFaultV;
    for (int k = 0; k < kSpinDim<Dim> && q < 0; ++k) if (!compat::isfinite(omega(i, k))) q = kFaultOmega;
    for (int k = 0; k < Dim && q < 0; ++k) if (!compat::isfinite(force(i, k))) q = kFaultForce;
    for (int k = 0; k < kSpinDim<Dim> && q < 0; ++k) if (!compat::isfinite(moment(i, k))) q = kFaultMoment;
    for (int k = 0; k < Dim && q < 0 && bounded; ++k) if (!(x(i, k) >= lo[k] && x(i, k) <= hi[k])) q = kFaultEscaped;
    if (q >= 0 && q * n + i < m) m = q * n + i;
  }, DeviceMin(sums_.fault));
  // The kinetic-energy bookkeeping begins after step 0.
  const bool kinetic = config_.kinetic_energy_factor > 0.0 && step_ > 0;
  // With a halo this rank's part (owned particles, pairs of owned first particles), summed over
  // the ranks when the report is judged.
  const auto skip = ghosts();
  const bool skipping = skip.extent(0) > 0;
  if (kinetic || energy_balance) kinetic_energy(particles_, sums_.kinetic, skip);
  if (kinetic) {
    Kokkos::parallel_reduce("fastest_particle", particles_.count, KOKKOS_LAMBDA(int p, Fastest::value_type& m) {
      double v2 = 0.0;
      for (int k = 0; k < Dim; ++k) v2 += v(p, k) * v(p, k);
      if (v2 > m.val || (v2 == m.val && p < m.loc)) { m.val = v2; m.loc = p; }
    }, Fastest(sums_.fastest));
  }
  if (energy_balance) {
    refresh_joint_energies();
    auto stored = contacts_.elastic_energy;
    auto first = contacts_.first;
    Kokkos::parallel_reduce("elastic_energy", contacts_.count, KOKKOS_LAMBDA(int c, double& s) {
      if (!(skipping && skip(first(c)))) s += stored(c);
    }, sums_.elastic);
  }
  // The findings into the report, with the rows of the particles they name as they are now.
  auto report = report_; auto fault = sums_.fault; auto kinetic_sum = sums_.kinetic;
  auto fastest = sums_.fastest; auto elastic = sums_.elastic; auto energy = tallies_.energy;
  auto wall_sums = tallies_.wall_sums;
  Kokkos::parallel_for("fault_check_report", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    StepReport<Dim>& r = report();
    r.fault = fault();
    if (r.fault != Kokkos::reduction_identity<long>::min()) {
      const int i = static_cast<int>(r.fault % n);
      for (int k = 0; k < 3; ++k) {
        r.fault_state[k] = k < Dim ? x(i, k) : 0.0;
        r.fault_state[3 + k] = k < Dim ? v(i, k) : 0.0;
        r.fault_state[6 + k] = k < kSpinDim<Dim> ? omega(i, k) : 0.0;
        r.fault_state[9 + k] = k < Dim ? force(i, k) : 0.0;
      }
    }
    if (kinetic || energy_balance) {
      r.kinetic = kinetic_sum();
      for (int k = 0; k < StepTallies::kCount; ++k) r.energy[k] = energy(k);
    }
    if (kinetic) {
      r.fastest_speed2 = fastest().val;
      r.fastest = fastest().loc;
      for (int k = 0; k < Dim; ++k) r.fastest_x[k] = x(r.fastest, k);
    }
    if (energy_balance) {
      r.elastic = elastic();
      for (int j = 0; j < kMaxWalls * WallColumn<Dim>::kCount; ++j) r.wall_sums[j] = wall_sums(j);
    }
  });
  check_pending_ = true;
  checked_in_step_ = in_step_;
  checked_step_ = in_step_ ? step_ + 1 : step_;
  check_kinetic_ = kinetic;
  check_balance_ = energy_balance;
}

// "at step 10 (t = 1e-05 s; it arose in steps 6 to 10, faults.check_interval = 5)": a check at
// the end of a step covers the steps since the last one that found nothing; a rebuild's check
// looks within a step.
template <int Dim>
std::string Simulation<Dim>::fault_steps() const {
  std::ostringstream o;
  o.precision(6);
  if (checked_in_step_) {
    o << "during step " << checked_step_ << " (after its drift, t = " << time_ + step_dt_ << " s)";
    return o.str();
  }
  o << "at step " << checked_step_ << " (t = " << time_ << " s";
  if (checked_step_ - clean_step_ > 1)
    o << "; it arose in steps " << clean_step_ + 1 << " to " << checked_step_
      << ", faults.check_interval = " << config_.fault_check_interval;
  o << ")";
  return o.str();
}

template <int Dim>
void Simulation<Dim>::judge_checks(const StepReport<Dim>& report, bool kinetic, bool energy_balance) const {
  StepReport<Dim> r = report;
  const bool fault = r.fault != Kokkos::reduction_identity<long>::min();
  if (halo_) {
    // Every rank stops when one finds a fault (that one names the particle); the energies are
    // the whole model's.
    const double faulty = halo_->max_over_ranks(fault ? halo_->rank() : -1);
    if (!fault && faulty >= 0)
      throw RuntimeError("rank " + std::to_string(static_cast<int>(faulty)) + " found a particle with a fault " +
                         fault_steps() + "; the run is unstable: lower time.safety (or time.dt) or loading.platen_speed");
    if (kinetic || energy_balance) {
      double part[5] = {r.kinetic, r.elastic, r.energy[StepTallies::kDamping], r.energy[StepTallies::kSlipAndViscous],
                        r.energy[StepTallies::kBondBreakage]};
      halo_->sum_over_ranks(part, 5);
      r.kinetic = part[0];
      r.elastic = part[1];
      r.energy[StepTallies::kDamping] = part[2];
      r.energy[StepTallies::kSlipAndViscous] = part[3];
      r.energy[StepTallies::kBondBreakage] = part[4];
    }
    if (kinetic) r.fastest_speed2 = halo_->max_over_ranks(r.fastest_speed2);
  }
  if (fault) {
    const long n = particles_.count;
    const int q = static_cast<int>(r.fault / n), i = static_cast<int>(r.fault % n);
    std::ostringstream msg;
    msg.precision(6);
    msg << "particle " << (halo_ ? mirror_on_host(halo_->global_ids())(i) : i) << " " << fault_steps() << ": ";
    if (q == kFaultEscaped) {
      msg << "left the specimen's bounding region: x = " << components(&r.fault_state[0], Dim, "m") << ", outside ";
      for (int k = 0; k < Dim; ++k)
        msg << (k ? " x " : "") << "[" << config_.bounds_lo[k] << ", " << config_.bounds_hi[k] << "]";
      msg << " m";
    } else {
      msg << "its " << fault_quantity_name(q) << " is not finite (NaN or infinite): x = "
          << components(&r.fault_state[0], Dim, "m") << ", v = " << components(&r.fault_state[3], Dim, "m/s")
          << ", omega = " << components(&r.fault_state[6], kSpinDim<Dim>, "rad/s")
          << ", force = " << components(&r.fault_state[9], Dim, "N");
    }
    msg << "; the run is unstable: lower time.safety (or time.dt) or loading.platen_speed";
    throw RuntimeError(msg.str());
  }
  if (!checked_in_step_) clean_step_ = checked_step_;
  if (kinetic) {
    // In exact arithmetic kinetic <= initial + work in (elastic energy and losses are >= 0), so a
    // kinetic energy several times the energy put in was made by the integration: a blow-up.
    const double wall_work = r.energy[StepTallies::kWallWork];
    const double put_in = std::max(0.0, energy_.initial + wall_work + energy_.gravity_work);
    if (r.kinetic > config_.kinetic_energy_factor * put_in) {
      std::ostringstream msg;
      msg.precision(6);
      msg << "kinetic-energy blow-up at step " << step_ << " (t = " << time_ << " s): kinetic energy " << r.kinetic
          << " J is above faults.kinetic_energy_factor = " << config_.kinetic_energy_factor
          << " times the energy put in (initial + work of walls and gravity, " << put_in << " J); fastest: ";
      if (halo_) msg << std::sqrt(r.fastest_speed2) << " m/s";  // its particle may be another rank's
      else
        msg << "particle " << r.fastest << " at " << std::sqrt(r.fastest_speed2) << " m/s, x = "
            << components(r.fastest_x, Dim, "m");
      msg << "; the run is unstable: lower time.safety (or time.dt) or loading.platen_speed";
      throw RuntimeError(msg.str());
    }
  }
  if (!energy_balance) return;
  // The balance at the end of the step the check was launched in, from the report alone (its wall
  // sums were copied with the check: the next step's copy holds the same).
  using Col = WallColumn<Dim>;
  EnergyBalance e = energy_;
  StepTallies::into_balance(r.energy, e);
  e.kinetic = r.kinetic;
  e.elastic = r.elastic;
  for (int w = 0; w < wall_slots(); ++w) e.elastic += r.wall_sums[w * Col::kCount + Col::kElastic];
  // Friction, dashpots and damping book what they take, so an integrator that makes energy is not
  // seen in the kinetic energy (docs/stability.md): it shows in the residual instead.
  const double throughput = std::max(e.initial + std::fabs(e.wall_work) + std::fabs(e.gravity_work), e.stored());
  const double residual = e.error();
  if (!(std::fabs(residual) > config_.energy_error_limit * throughput)) return;
  std::ostringstream msg;
  msg.precision(6);
  msg << "energy-balance error at step " << step_ << " (t = " << time_ << " s): the residual (stored + losses - initial"
      << " - work in) is " << residual << " J, " << std::fabs(residual) / throughput << " times the energy put in or"
      << " stored (" << throughput << " J), above faults.energy_error_limit = " << config_.energy_error_limit
      << "; the integration makes or loses energy: the run is unstable: lower time.safety (or time.dt) or loading.platen_speed";
  throw RuntimeError(msg.str());
}

// Defined here, instantiated here; the rest of Simulation is instantiated in core/simulation.cpp.
#define FJDEM_SIMULATION_CHECKS(Dim)                                                               \
  template void Simulation<Dim>::assemble_report(bool) const;                                      \
  template void Simulation<Dim>::read_report() const;                                              \
  template void Simulation<Dim>::settle_checks() const;                                            \
  template void Simulation<Dim>::check_state() const;                                              \
  template void Simulation<Dim>::launch_checks(bool) const;                                        \
  template void Simulation<Dim>::judge_checks(const StepReport<Dim>&, bool, bool) const;          \
  template std::string Simulation<Dim>::fault_steps() const;
FJDEM_SIMULATION_CHECKS(2)
FJDEM_SIMULATION_CHECKS(3)
#undef FJDEM_SIMULATION_CHECKS

}  // namespace fjdem
