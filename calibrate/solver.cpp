// The solver of `fjdem calibrate`, independent of DEM: Broyden / secant steps on logarithms
// (solve_secant), space mapping between a cheap and a full model (solve_mapped), and the pairing
// of parameters with their main targets (docs/calibration.md).
#include "calibrate/calibration.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fjdem {

namespace {

// Depth-first search over the assignments of distinct targets to parameters (or none).
struct Assignment {
  const std::vector<double>& prior;
  int targets, parameters;
  std::vector<int> current, best;
  std::vector<bool> used;
  int best_count = -1;
  double best_score = -INFINITY;

  void search(int j, int count, double score) {
    if (j == parameters) {
      if (count > best_count || (count == best_count && score > best_score)) {
        best_count = count;
        best_score = score;
        best = current;
      }
      return;
    }
    current[j] = -1;
    search(j + 1, count, score);
    for (int i = 0; i < targets; ++i) {
      const double s = std::fabs(prior[i * parameters + j]);
      if (used[i] || s == 0.0) continue;
      used[i] = true;
      current[j] = i;
      search(j + 1, count + 1, score + std::log(s));
      used[i] = false;
    }
    current[j] = -1;
  }
};

}  // namespace

std::vector<int> main_targets(const std::vector<double>& prior, int targets, int parameters) {
  // The pairing with the most pairs, and among those the largest product of sensitivities
  // (e.g. phi_B goes to E0, not to the UCS it also moves, when sigma_t can take the UCS).
  Assignment a{prior, targets, parameters, std::vector<int>(parameters, -1), std::vector<int>(parameters, -1),
               std::vector<bool>(targets, false)};
  a.search(0, 0, 0.0);
  return a.best;
}

namespace {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

// Worst error in units of its tolerance (<= 1: every target met).
double worst_error(const CalibrationIteration& it, const std::vector<double>& tolerance) {
  if (it.measured.empty()) return INFINITY;
  double worst = 0;
  for (std::size_t i = 0; i < it.errors.size(); ++i) worst = std::max(worst, std::fabs(it.errors[i]) / tolerance[i]);
  return worst;
}

// The sensitivities a noisy secant may estimate stay within a factor kTrust of the prior and
// keep its sign: the scaling laws are known to that accuracy, a measurement step is not.
constexpr double kTrust = 5.0;
// Steps smaller than this (in ln p) carry more noise than slope: the secant is not updated.
constexpr double kSmallestUpdateStep = 1e-3;
// A step whose misfit exceeds the best one's by this factor is a step too far.
constexpr double kWorse = 1.5;

void keep_trusted(Matrix& J, const Matrix& prior, const std::vector<int>& target_of) {
  for (int j = 0; j < J.cols(); ++j) {
    const int i = target_of[j];
    if (i < 0 || prior(i, j) == 0.0) continue;
    const double p = prior(i, j);
    double v = J(i, j);
    if (v * p <= 0) v = p;
    const double lo = std::fabs(p) / kTrust, hi = std::fabs(p) * kTrust;
    J(i, j) = std::copysign(std::min(hi, std::max(lo, std::fabs(v))), p);
  }
}

// Fills errors and within_tolerance of an evaluation from its measurement (cleared when it failed).
void assess(CalibrationIteration& it, const std::vector<double>& targets, const std::vector<double>& tolerance) {
  const std::size_t m = targets.size();
  const bool ok = it.measured.size() == m &&
                  std::all_of(it.measured.begin(), it.measured.end(), [](double v) { return std::isfinite(v) && v > 0; });
  it.errors.clear();
  if (!ok) it.measured.clear();
  for (std::size_t i = 0; ok && i < m; ++i) it.errors.push_back(it.measured[i] / targets[i] - 1.0);
  it.within_tolerance = ok && worst_error(it, tolerance) <= 1.0;
}

Vector log_residual(const std::vector<double>& measured, const std::vector<double>& targets) {
  Vector r(targets.size());
  for (std::size_t i = 0; i < targets.size(); ++i) r(i) = std::log(measured[i] / targets[i]);
  return r;
}

// Evaluates `model` at `point`, assesses it and appends it to `history` (shown to on_iteration).
CalibrationIteration evaluate_into(const CalibrationModel& model, const std::vector<double>& point,
                                   const std::vector<double>& targets, const std::vector<double>& tolerance,
                                   std::vector<CalibrationIteration>& history,
                                   const std::function<void(const CalibrationIteration&)>& on_iteration) {
  CalibrationIteration it;
  it.index = static_cast<int>(history.size()) + 1;
  it.parameters = point;
  it.measured = model(point, it);
  assess(it, targets, tolerance);
  history.push_back(it);
  if (on_iteration) on_iteration(it);
  return it;
}

}  // namespace

SecantState solve_secant(const CalibrationModel& model, const std::vector<double>& start,
                         const std::vector<double>& targets, const SecantOptions& options,
                         const std::function<void(const CalibrationIteration&)>& on_iteration,
                         const std::function<std::string()>& check_budget, SecantState state) {
  const int n = static_cast<int>(start.size()), m = static_cast<int>(targets.size());
  if (static_cast<int>(options.prior.size()) != m * n || static_cast<int>(options.lower.size()) != n ||
      static_cast<int>(options.upper.size()) != n || static_cast<int>(options.tolerance.size()) != m ||
      (!options.start_measured.empty() && static_cast<int>(options.start_measured.size()) != m))
    throw std::logic_error("solve_secant: sizes of prior, bounds, tolerances or start measurement do not match");
  const Matrix prior = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(options.prior.data(), m, n);
  const bool carried = static_cast<int>(state.sensitivity.size()) == m * n;
  Matrix J = prior;
  if (carried)
    J = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(state.sensitivity.data(), m, n);
  const std::vector<int> target_of = main_targets(options.prior, m, n);
  Vector lo(n), hi(n), weight(m);
  for (int j = 0; j < n; ++j) {
    lo(j) = std::log(options.lower[j]);
    hi(j) = std::log(options.upper[j]);
  }
  for (int i = 0; i < m; ++i) weight(i) = 1.0 / options.tolerance[i];
  const double max_step = std::log(options.max_step_factor);
  double trust = max_step;  // the largest change of any ln p in one step (a trust region)
  auto misfit = [&](const Vector& residual) { return (weight.asDiagonal() * residual).norm(); };

  int evaluations = 0;
  double best = INFINITY;
  bool met = false;  // some evaluation has every target within tolerance
  auto consider = [&](const CalibrationIteration& it) {
    const double worst = worst_error(it, options.tolerance);
    if (worst < best) {
      best = worst;
      state.parameters = it.parameters;
    }
    if (it.within_tolerance && !met) {
      met = true;
      state.parameters = it.parameters;
    }
  };
  auto evaluate = [&](const Vector& x, Vector& r) {
    std::vector<double> point(n);
    for (int j = 0; j < n; ++j) point[j] = std::exp(x(j));
    const CalibrationIteration it = evaluate_into(model, point, targets, options.tolerance, state.history, on_iteration);
    ++evaluations;
    if (!it.measured.empty()) r = log_residual(it.measured, targets);
    consider(it);
    return !it.measured.empty();
  };
  auto stop_for_budget = [&] {
    if (evaluations >= options.max_evaluations) {
      state.stop_reason = "most evaluations of this stage reached";
      return true;
    }
    const std::string reason = check_budget ? check_budget() : "";
    if (!reason.empty()) state.stop_reason = reason;
    return !reason.empty();
  };

  Vector x(n), r(m);
  for (int j = 0; j < n; ++j) x(j) = std::min(hi(j), std::max(lo(j), std::log(start[j])));
  state.converged = false;
  if (!options.start_measured.empty()) {
    CalibrationIteration given;
    given.parameters = start;
    given.measured = options.start_measured;
    assess(given, targets, options.tolerance);
    r = log_residual(given.measured, targets);
    consider(given);
  } else if (!evaluate(x, r)) {
    state.stop_reason = "the first evaluation failed";
    return state;
  }
  Vector x_best = x, r_best = r;

  // Measured first sensitivities: one forward difference per parameter (backward at the upper
  // bound). The Newton steps then start from the best of these points.
  bool stopped = false;
  if (options.difference_step > 0 && !carried) {
    for (int j = 0; j < n && !met; ++j) {
      if ((stopped = stop_for_budget())) break;
      Vector xj = x;
      xj(j) = x(j) + options.difference_step <= hi(j) ? x(j) + options.difference_step : x(j) - options.difference_step;
      Vector rj;
      if (!evaluate(xj, rj)) continue;  // the prior column stays
      J.col(j) = (rj - r) / (xj(j) - x(j));
      if (misfit(rj) < misfit(r_best)) {
        x_best = xj;
        r_best = rj;
      }
    }
    x = x_best;
    r = r_best;
  }
  // A noisy secant may move J only within a factor kTrust of where this stage began.
  const Matrix anchor = options.difference_step > 0 || carried ? J : prior;

  for (; !stopped;) {
    if (met) {
      state.converged = true;
      state.stop_reason = "every target within its tolerance";
      break;
    }
    if (stop_for_budget()) break;
    // The step: Newton on the coupled system (least squares, weighted by 1/tolerance), or one
    // secant step per parameter on its main target with the others held.
    Vector step = Vector::Zero(n);
    if (options.broyden) {
      const Matrix WJ = weight.asDiagonal() * J;
      step = -WJ.completeOrthogonalDecomposition().solve(weight.asDiagonal() * r);
    } else {
      for (int j = 0; j < n; ++j)
        if (target_of[j] >= 0) step(j) = -r(target_of[j]) / J(target_of[j], j);
    }
    const double largest = step.cwiseAbs().maxCoeff();
    if (largest > trust) step *= trust / largest;  // keeps the direction
    Vector x_new = (x + step).cwiseMax(lo).cwiseMin(hi);
    if ((x_new - x).cwiseAbs().maxCoeff() < 1e-9) {
      state.stop_reason = "the targets are out of reach within the bounds (every step would leave them)";
      break;
    }
    Vector r_new;
    bool ok = evaluate(x_new, r_new);
    for (int halving = 0; !ok && halving < 2 && evaluations < options.max_evaluations; ++halving) {
      x_new = x + 0.5 * (x_new - x);  // a failed run (instability): retry nearer the last good point
      ok = evaluate(x_new, r_new);
    }
    if (!ok) {
      state.stop_reason = "runs failed near the last good point";
      break;
    }
    const Vector dx = x_new - x, dr = r_new - r;
    if (options.broyden) {
      if (dx.norm() > kSmallestUpdateStep) J += (dr - J * dx) * dx.transpose() / dx.squaredNorm();
    } else {
      for (int j = 0; j < n; ++j) {
        const int i = target_of[j];
        if (i >= 0 && std::fabs(dx(j)) > kSmallestUpdateStep) J(i, j) = dr(i) / dx(j);
      }
    }
    keep_trusted(J, anchor, target_of);
    // Trust region: a step that made the misfit clearly worse than the best point's sends the
    // next step from the best point with half the reach (the secant it gave is kept); a better
    // point widens the reach again.
    if (misfit(r_new) < misfit(r_best)) {
      x_best = x_new;
      r_best = r_new;
      trust = std::min(max_step, 1.5 * trust);
    } else if (misfit(r_new) > kWorse * misfit(r_best)) {
      trust *= 0.5;
      x_new = x_best;
      r_new = r_best;
    }
    if (trust < kSmallestUpdateStep) {
      state.stop_reason = "steps shrank below the noise of the measurements";
      break;
    }
    x = x_new;
    r = r_new;
  }
  state.sensitivity.assign(static_cast<std::size_t>(m) * n, 0.0);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) state.sensitivity[i * n + j] = J(i, j);
  return state;
}

SecantState solve_mapped(const CalibrationModel& cheap, const CalibrationModel& full, const std::vector<double>& start,
                         const std::vector<double>& targets, const SecantOptions& options, int cheap_evaluations,
                         int full_evaluations, const std::function<void(const CalibrationIteration&)>& on_iteration,
                         const std::function<std::string()>& check_budget,
                         const std::function<void(const std::vector<double>& ratio)>& on_mapping) {
  const std::size_t m = targets.size();
  SecantState result;
  double best_full = INFINITY;
  // One evaluation of the full model, kept in the history; true when it met every target.
  auto evaluate_full = [&](const std::vector<double>& point, std::vector<double>& measured) {
    const CalibrationIteration it = evaluate_into(full, point, targets, options.tolerance, result.history, on_iteration);
    measured = it.measured;
    const double worst = worst_error(it, options.tolerance);
    if (worst < best_full) {
      best_full = worst;
      result.parameters = point;
    }
    return it.within_tolerance;
  };

  std::vector<double> point = start, full_measured, cheap_measured;
  int full_done = 0, cheap_done = 0;
  SecantState cheap_state;  // carries J from one cheap stage to the next
  for (;;) {
    ++full_done;
    if (evaluate_full(point, full_measured)) {
      result.converged = true;
      result.stop_reason = "every target within its tolerance";
      break;
    }
    if (full_measured.empty()) {
      result.stop_reason = "the run on the full model failed";
      break;
    }
    if (full_done >= full_evaluations) {
      result.stop_reason = "most evaluations of the full model reached";
      break;
    }
    if (cheap_measured.empty()) {  // the cheap model at the same point
      const CalibrationIteration it = evaluate_into(cheap, point, targets, options.tolerance, result.history, on_iteration);
      ++cheap_done;
      if (it.measured.empty()) {
        result.stop_reason = "the run on the cheap model failed";
        break;
      }
      cheap_measured = it.measured;
    }
    std::vector<double> ratio(m), mapped(m);
    for (std::size_t i = 0; i < m; ++i) {
      ratio[i] = full_measured[i] / cheap_measured[i];
      mapped[i] = targets[i] / ratio[i];
    }
    if (on_mapping) on_mapping(ratio);
    const std::string reason = check_budget ? check_budget() : "";
    if (!reason.empty() || cheap_done >= cheap_evaluations) {
      result.stop_reason = reason.empty() ? "most evaluations of the cheap model reached" : reason;
      break;
    }
    // The cheap stage aims at half the tolerance: the ratio holds only near where it was measured.
    SecantOptions stage = options;
    for (double& t : stage.tolerance) t *= 0.5;
    stage.start_measured = cheap_measured;
    stage.max_evaluations = cheap_evaluations - cheap_done;
    const std::size_t before = result.history.size();
    const std::vector<double> stage_start = point;
    cheap_state.history = result.history;
    cheap_state = solve_secant(cheap, point, mapped, stage, on_iteration, check_budget, cheap_state);
    cheap_done += static_cast<int>(cheap_state.history.size() - before);
    result.history = cheap_state.history;
    result.sensitivity = cheap_state.sensitivity;
    point = cheap_state.parameters;
    if (point == stage_start) {
      result.stop_reason = "the cheap stage found no better point than the last full evaluation";
      break;
    }
    cheap_measured.clear();  // the cheap measurement at the new point, for the next ratio
    for (std::size_t k = before; k < result.history.size(); ++k)
      if (result.history[k].parameters == point && !result.history[k].measured.empty()) cheap_measured = result.history[k].measured;
  }
  return result;
}

}  // namespace fjdem
