#include <catch2/catch.hpp>

#include <cmath>

#include "core/simulation.hpp"
#include "tests/spaces.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

// Two particles approaching along x at +-speed, their surfaces `gap` apart.
template <int Dim>
Particles<Dim> two_particles(double r, double gap, double speed) {
  return testing::make_particles<Dim>({{0, 0, 0}, {2 * r + gap, 0, 0}}, {{speed, 0, 0}, {-speed, 0, 0}}, r);
}

template <int Dim>
void head_on_collision() {
  const double r = 1e-3, speed = 0.05;
  auto p = two_particles<Dim>(r, 1e-6, speed);
  SimulationConfig config;
  config.law.friction = 0.0;
  const double kn = pair_normal_stiffness<Dim>(r, r, config.law);
  const double m = 2500.0 * particle_volume<Dim>(r);
  const double duration = kPi * std::sqrt(0.5 * m / kn);
  config.fixed_dt = duration / 1000.0;
  Simulation<Dim> sim(p, WallSet<Dim>{}, config);

  double start = -1, end = -1;
  while (sim.time() < 3 * duration) {
    sim.step();
    const bool touching = sim.touching_contacts() == 1;
    if (touching && start < 0) start = sim.time();
    if (!touching && start >= 0 && end < 0) end = sim.time();
  }
  REQUIRE(start > 0);
  REQUIRE(end > start);
  // Contact onset and loss are seen at whole steps: the measured duration is within 2 dt.
  CHECK(std::fabs((end - start) - duration) <= 2.0 * config.fixed_dt);
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
  const double restitution = (v(1, 0) - v(0, 0)) / (2 * speed);
  // Velocity Verlet on a linear spring: the energy error is O((w dt)^2) ~ 1e-5 here.
  CHECK(restitution == Approx(1.0).margin(1e-4));
  CHECK(v(0, 0) == Approx(-speed).epsilon(1e-4));
}

}  // namespace

TEST_CASE("two disks colliding head-on separate after pi sqrt(m*/k) with restitution 1", "[contact][2d]") {
  head_on_collision<2>();
}

TEST_CASE("two spheres colliding head-on separate after pi sqrt(m*/k) with restitution 1", "[contact][3d]") {
  head_on_collision<3>();
}

namespace {

struct SlidingContact {
  Vec<3> shear_force;
  ContactForce<3> force;
};

// `steps` evaluations of the linear law at a fixed gap and sliding velocity, on Space.
template <class Space>
SlidingContact slide(const ContactLaw& law, double gap, int steps, const Vec<3>& start) {
  const double kn = 1e6, dt = 1e-6;
  return testing::run_on<Space>(KOKKOS_LAMBDA() {
    const Vec<3> n{{0, 0, 1}}, du{{1.0, 0.5, 0}};
    SlidingContact out{start, ContactForce<3>{}};
    for (int s = 0; s < steps; ++s) out.force = linear_contact_law<3>(n, gap, du, kn, 1.0, law, dt, out.shear_force);
    return out;
  });
}

}  // namespace

TEMPLATE_LIST_TEST_CASE("Coulomb limit: the shear force of a sliding contact is mu times the normal force", "[contact]",
                        testing::EnabledSpaces) {
  INFO("execution space " << TestType::name());
  ContactLaw law;
  law.friction = 0.3;
  const Vec<3> du{{1.0, 0.5, 0}};
  SlidingContact c = slide<TestType>(law, -1e-6, 1000, Vec<3>::zero());
  const double normal = 1e6 * 1e-6;
  CHECK(norm(c.shear_force) == Approx(0.3 * normal).epsilon(1e-12));
  // The shear force opposes the sliding direction.
  CHECK(dot(c.shear_force, du) < 0);
  CHECK(c.force.dissipated > 0);
  // Separated surfaces: no force, history cleared.
  c = slide<TestType>(law, 1e-9, 1, c.shear_force);
  CHECK(norm(c.force.on_b) == 0.0);
  CHECK(norm(c.shear_force) == 0.0);
}
