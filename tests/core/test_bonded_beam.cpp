// A chain of bonded disks: its axial and bending stiffness against the discrete-beam answer.
#include <catch2/catch.hpp>

#include <cmath>

#include "core/simulation.hpp"

using namespace fjdem;

namespace {

constexpr int kParticles = 11;
constexpr double kRadius = 1e-3;

// Disks touching along x; the root is clamped (velocity and spin), the tip's velocity is set.
Simulation<2> bonded_chain() {
  Particles<2> p(kParticles);
  auto x = Kokkos::create_mirror_view(p.x);
  auto r = Kokkos::create_mirror_view(p.radius);
  auto fixed = Kokkos::create_mirror_view(p.fixed);
  Kokkos::deep_copy(x, 0.0);
  Kokkos::deep_copy(fixed, 0);
  for (int i = 0; i < kParticles; ++i) {
    x(i, 0) = 2 * kRadius * i;
    r(i) = kRadius;
  }
  fixed(0) = kFixVelocity | kFixSpin;
  fixed(kParticles - 1) = kFixVelocity;
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.radius, r);
  Kokkos::deep_copy(p.fixed, fixed);
  assign_mass(p, 2500.0);
  SimulationConfig config;
  config.flat_joints = true;
  config.joint_law.tensile_strength = config.joint_law.cohesion = 1e15;  // elastic only
  config.local_damping = 0.7;
  config.range = 0.1 * kRadius;
  Simulation<2> sim(p, WallSet<2>{}, config);
  JointInstallation how;
  how.installation_gap = 0.1 * kRadius;
  REQUIRE(sim.install_flat_joints(how).bonded_joints == kParticles - 1);
  return sim;
}

// Moves the tip by `displacement` along `axis`, holds it, waits for rest; returns the force
// the chain exerts on the tip.
Vec<2> tip_force(Simulation<2>& sim, int axis, double displacement) {
  auto& p = sim.particles();
  const int steps = 2000;
  const double speed = displacement / (steps * sim.dt());
  auto v = Kokkos::subview(p.v, kParticles - 1, axis);
  Kokkos::deep_copy(v, speed);
  sim.run(steps);
  Kokkos::deep_copy(v, 0.0);
  sim.run(60000);
  auto force = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.force);
  return Vec<2>{{force(kParticles - 1, 0), force(kParticles - 1, 1)}};
}

}  // namespace

TEST_CASE("a bonded 2D chain pulled at its tip has the series stiffness kn A / (N - 1)", "[flat-joint][beam][2d]") {
  Simulation<2> sim = bonded_chain();
  const auto& law = sim.config().joint_law;
  const double delta = 1e-8;
  const Vec<2> f = tip_force(sim, 0, delta);
  const double kn = law.modulus / (2 * kRadius);
  const double area = interface_area<2>(law.radius_multiplier * kRadius);
  const double expected = kn * area * delta / (kParticles - 1);
  // Static after damping: the residual is the decay of the last oscillation (< 1e-4).
  CHECK(-f[0] == Approx(expected).epsilon(1e-3));
}

TEST_CASE("a bonded 2D cantilever deflects as a discrete beam of bending and shear springs", "[flat-joint][beam][2d]") {
  Simulation<2> sim = bonded_chain();
  const auto& law = sim.config().joint_law;
  const double delta = 1e-8;
  const Vec<2> f = tip_force(sim, 1, delta);
  // Joint j (between disks j and j+1) sits at x = (2j + 1) R and carries the tip force F and the
  // moment F (x_tip - x_j); its relative rotation M / kb and shear slip F / (ks A) add up to the
  // tip deflection: delta = F sum_j [(x_tip - x_j)^2 / kb + 1 / (ks A)].
  const double kn = law.modulus / (2 * kRadius), ks = kn / law.stiffness_ratio;
  const double rbar = law.radius_multiplier * kRadius;
  double kb = 0;  // kn sum Ae re^2
  for (int e = 0; e < law.elements; ++e) {
    double area, off[2];
    element_geometry<2>(law, e, rbar, area, off);
    kb += kn * area * off[0] * off[0];
  }
  const double area = interface_area<2>(rbar);
  const double x_tip = 2 * kRadius * (kParticles - 1);
  double compliance = 0;
  for (int j = 0; j < kParticles - 1; ++j) {
    const double arm = x_tip - (2 * j + 1) * kRadius;
    compliance += arm * arm / kb + 1 / (ks * area);
  }
  CHECK(-f[1] == Approx(delta / compliance).epsilon(1e-3));
}
