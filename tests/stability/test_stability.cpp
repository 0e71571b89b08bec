// Stiff and extreme cases (issue 7, docs/stability.md): the automatic time step keeps the energy
// of an unloaded, undamped packing bounded, or the run refuses to start; a forced time step of
// twice the critical one is caught by the run's own fault check and stopped with a message.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <cmath>
#include <random>
#include <regex>
#include <string>

#include "core/errors.hpp"
#include "core/packing.hpp"
#include "core/simulation.hpp"
#include "core/specimen.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

// A small 2D packing, 12 x 24 mean radii (about 60 disks at the default radius ratio): small
// enough for 1e5 steps in a couple of seconds on Serial.
Scene small_scene(double mean_radius) {
  Scene s;
  s.seed = 11;
  s.specimen.mean_radius = mean_radius;
  s.specimen.width = 12 * mean_radius;
  s.specimen.height = 24 * mean_radius;
  s.specimen.expansion_steps = 1000;
  s.specimen.max_relax_steps = 4000;
  return s;
}

// Undamped: any growth of the energy is made by the integrator, none is hidden by damping.
SimulationConfig undamped_config(const Scene& s) {
  SimulationConfig c;
  c.law.modulus = s.material.effective_modulus;
  c.law.stiffness_ratio = s.material.stiffness_ratio;
  c.law.radius_multiplier = s.material.radius_multiplier;
  c.law.friction = s.material.friction;  // friction on: shear springs (kappa) take part
  c.local_damping = 0.0;
  c.safety = s.time.safety;
  c.fixed_dt = s.time.dt;
  c.force_dt = s.time.force_dt;
  c.kinetic_energy_factor = 10.0;  // the laboratory's default fault check stays on
  c.fault_check_interval = 10;
  return c;
}

// Random velocities of a given fraction of the wave speed sqrt(E*/rho): an impact at v makes
// overlaps of about (v / c) R, so 1e-3 moves the contacts without crushing the packing.
void shake(Particles<2>& p, double speed, unsigned seed) {
  auto v = Kokkos::create_mirror_view(p.v);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-speed, speed);
  for (int i = 0; i < p.count; ++i)
    for (int k = 0; k < 2; ++k) v(i, k) = u(rng);
  Kokkos::deep_copy(p.v, v);
}

struct Packed {
  SpecimenData specimen;
  Particles<2> particles;
};

Packed pack(const Scene& scene) {
  Progress quiet(false, 1.0);
  Packed out{pack_specimen<2>(scene, quiet), {}};
  out.particles = particles_from_specimen<2>(out.specimen, scene.material.density);
  return out;
}

WallSet<2> box(const SpecimenData& sp) { return container_walls<2>("rectangle", sp.width, 1.0, sp.height, 0.0, 0.0); }

double wave_speed(const Scene& s) { return std::sqrt(s.material.effective_modulus / s.material.density); }

struct Outcome {
  long steps = 0;
  double dt = 0, critical = 0;
  double max_error = 0;   // largest |energy balance residual| / initial energy over the samples
  double end_stored = 0;  // kinetic + elastic at the end / initial
  long rebuilds = 0;
};

// Runs without loading (walls at rest, no gravity) and samples the energy balance every 100
// steps. Walls do no work, so kinetic + elastic + losses must stay equal to the initial energy.
Outcome run_unloaded(Simulation<2>& sim, long steps) {
  Outcome o;
  o.dt = sim.dt();
  o.critical = sim.critical_dt();
  const double initial = sim.energy().initial;
  REQUIRE(initial > 0);
  for (long s = 0; s < steps; s += 100) {
    sim.run(100);
    const auto e = sim.energy();
    REQUIRE(std::isfinite(e.error()));
    o.max_error = std::max(o.max_error, std::fabs(e.error()) / initial);
  }
  o.steps = sim.step_count();
  o.end_stored = sim.energy().stored() / initial;
  o.rebuilds = sim.neighbors().rebuilds();
  return o;
}

// Verlet's energy oscillates by O((w dt)^2) about a conserved shadow energy; at safety 0.8 the
// highest modes carry little of the energy and the residual measured on these packings stays
// below a few per mille (docs/stability.md). A blow-up grows by orders of magnitude within a few
// hundred steps (the 2x-critical case below), so 2 % separates the two with a wide margin.
constexpr double kEnergyTolerance = 0.02;

void require_bounded(const Outcome& o, long steps) {
  INFO("dt " << o.dt << " s, critical " << o.critical << " s, steps " << o.steps << ", max |error|/initial "
             << o.max_error << ", stored at end / initial " << o.end_stored << ", rebuilds " << o.rebuilds);
  REQUIRE(o.steps == steps);
  CHECK(o.max_error < kEnergyTolerance);
  // No growth: friction only takes energy out; allow the same Verlet oscillation.
  CHECK(o.end_stored < 1.0 + kEnergyTolerance);
  // Contacts were made and lost (the list was rebuilt): not a frozen lattice.
  CHECK(o.rebuilds > 1);
}

// The time step as the spec defines it, for one free particle against a wall (the bound the
// engine applies to every particle): dt <= safety * sqrt(m / kn_wall).
double free_particle_bound(const Particles<2>& p, const ContactLaw& law, double safety) {
  auto m = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.mass);
  auto r = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.radius);
  double smallest = 1e300;
  for (int i = 0; i < p.count; ++i)
    smallest = std::min(smallest, std::sqrt(m(i) / wall_normal_stiffness<2>(r(i), law)));
  return safety * smallest;
}

constexpr long kSteps = 100000;

}  // namespace

TEST_CASE("E* = 100 GPa with 0.1 mm disks: the automatic time step keeps the energy bounded over 1e5 steps",
          "[stability]") {
  Scene scene = small_scene(1e-4);
  scene.material.effective_modulus = 100e9;
  Packed pk = pack(scene);
  shake(pk.particles, 1e-3 * wave_speed(scene), 1);
  Simulation<2> sim(pk.particles, box(pk.specimen), undamped_config(scene));
  // dt is the spec's: never above safety x the single-contact bound of the lightest disk.
  CHECK(sim.dt() <= free_particle_bound(sim.particles(), sim.config().law, scene.time.safety) * (1 + 1e-12));
  CHECK(sim.dt() > 0);
  require_bounded(run_unloaded(sim, kSteps), kSteps);
}

TEST_CASE("stiffness ratios kappa = 1, 2.5 and 10: energy bounded (rotational limit included)", "[stability]") {
  for (double kappa : {1.0, 2.5, 10.0}) {
    INFO("kappa " << kappa);
    Scene scene = small_scene(0.42e-3);
    scene.material.stiffness_ratio = kappa;
    Packed pk = pack(scene);
    shake(pk.particles, 1e-3 * wave_speed(scene), 2);
    Simulation<2> sim(pk.particles, box(pk.specimen), undamped_config(scene));
    require_bounded(run_unloaded(sim, kSteps / 4), kSteps / 4);
  }
}

TEST_CASE("radius ratio 10: the small disks set the time step and the energy stays bounded", "[stability]") {
  Scene scene = small_scene(0.42e-3);
  scene.specimen.radius_ratio = 10.0;
  scene.specimen.width = 20 * scene.specimen.mean_radius;
  scene.specimen.height = 20 * scene.specimen.mean_radius;
  Packed pk = pack(scene);
  const auto r = pk.specimen.radius;
  const double ratio = *std::max_element(r.begin(), r.end()) / *std::min_element(r.begin(), r.end());
  INFO("disks " << r.size() << ", drawn Rmax/Rmin " << ratio);
  REQUIRE(ratio > 7.0);  // the packing really holds disks an order of magnitude apart
  shake(pk.particles, 1e-3 * wave_speed(scene), 3);
  Simulation<2> sim(pk.particles, box(pk.specimen), undamped_config(scene));
  CHECK(sim.dt() <= free_particle_bound(sim.particles(), sim.config().law, scene.time.safety) * (1 + 1e-12));
  require_bounded(run_unloaded(sim, kSteps), kSteps);
}

TEST_CASE("a packing locked in at 100 MPa between walls: energy bounded", "[stability]") {
  Scene scene = small_scene(0.42e-3);
  scene.material.effective_modulus = 10e9;  // rock-like; at 1 GPa 100 MPa would overlap 35 % of R
  scene.specimen.locked_in_stress = 100e6;
  Packed pk = pack(scene);
  INFO("locked-in stress " << pk.specimen.locked_in_stress << " Pa, mean overlap / R " << pk.specimen.mean_overlap_ratio);
  // The packing's servo holds the walls within 5 % of the target (docs/model.md, Packing); 10 %
  // leaves room for the relaxation ending on its step limit instead.
  REQUIRE(pk.specimen.locked_in_stress == Approx(100e6).epsilon(0.1));
  shake(pk.particles, 1e-3 * wave_speed(scene), 4);
  Simulation<2> sim(pk.particles, box(pk.specimen), undamped_config(scene));
  const auto m = measure_specimen<2>(sim.walls(), sim.wall_loads());
  CHECK(m.axial_stress == Approx(100e6).epsilon(0.1));
  CHECK(m.lateral_stress == Approx(100e6).epsilon(0.1));
  require_bounded(run_unloaded(sim, kSteps), kSteps);
}

TEST_CASE("a single disk 1e6 times heavier or lighter than the others: energy bounded", "[stability]") {
  for (double factor : {1e6, 1e-6}) {
    INFO("mass factor " << factor);
    Scene scene = small_scene(0.42e-3);
    Packed pk = pack(scene);
    shake(pk.particles, 1e-3 * wave_speed(scene), 5);
    SimulationConfig config = undamped_config(scene);
    Simulation<2> normal(pk.particles, box(pk.specimen), config);
    const double dt_normal = normal.dt();
    // The disk in the middle of the packing (most contacts).
    Particles<2> p = pk.particles;
    const int odd = p.count / 2;
    auto m = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.mass);
    auto inertia = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.inertia);
    Particles<2> q(p.count);
    Kokkos::deep_copy(q.x, p.x);
    Kokkos::deep_copy(q.v, p.v);
    Kokkos::deep_copy(q.radius, p.radius);
    m(odd) *= factor;
    inertia(odd) *= factor;
    Kokkos::deep_copy(q.mass, m);
    Kokkos::deep_copy(q.inertia, inertia);
    Simulation<2> sim(q, box(pk.specimen), config);
    INFO("dt " << sim.dt() << " s against " << dt_normal << " s without the odd disk");
    if (factor < 1) {
      // dt ~ sqrt(m): the light disk sets it, 1e-3 of the normal one (within the spread of
      // contact counts and radii, a factor 3 either way).
      CHECK(sim.dt() < 3e-3 * dt_normal);
      CHECK(sim.dt() > 3e-4 * dt_normal);
    } else {
      CHECK(sim.dt() == Approx(dt_normal).epsilon(1e-12));  // a heavy disk does not lower it
    }
    require_bounded(run_unloaded(sim, kSteps / 2), kSteps / 2);
  }
}

TEST_CASE("platens at 10 m/s: no blow-up and the energy balance closes", "[stability]") {
  Scene scene = small_scene(0.42e-3);
  Packed pk = pack(scene);
  SimulationConfig config = undamped_config(scene);
  Simulation<2> sim(pk.particles, box(pk.specimen), config);
  sim.walls().wall[kBottomPlaten].velocity[1] = 10.0;
  sim.walls().wall[kTopPlaten].velocity[1] = -10.0;
  const double h0 = pk.specimen.height;
  // To 5 % axial strain: the platens each travel 2.5 % of the height.
  const long steps = static_cast<long>(std::ceil(0.025 * h0 / (10.0 * sim.dt())));
  double peak = 0;
  for (long s = 0; s < steps; ++s) {
    sim.step();
    peak = std::max(peak, measure_specimen<2>(sim.walls(), sim.wall_loads()).axial_stress);
  }
  const auto e = sim.energy();
  INFO("steps " << steps << ", dt " << sim.dt() << " s, wall work " << e.wall_work << " J, stored " << e.stored()
                << " J, slip " << e.slip_and_viscous << " J, error " << e.error() << " J, peak axial stress " << peak);
  REQUIRE(e.wall_work > 0);
  CHECK(peak > 0);
  // The trapezoid rule on the wall power and Verlet's kinetic energy are O(dt^2) accurate; at
  // 10 m/s a platen moves several per cent of a radius per step, and 1 % still separates a
  // closed balance from a blow-up (which is orders of magnitude off).
  CHECK(std::fabs(e.error()) < 0.01 * e.wall_work);
}

TEST_CASE("a forced time step of 2x the critical one is stopped by the run's fault check", "[stability]") {
  Scene scene = small_scene(0.42e-3);
  Packed pk = pack(scene);
  shake(pk.particles, 1e-3 * wave_speed(scene), 6);
  SimulationConfig config = undamped_config(scene);
  const double critical = Simulation<2>(pk.particles, box(pk.specimen), config).critical_dt();
  config.fixed_dt = 2.0 * critical;
  // Not forced, it is refused at the start with a message that says why.
  CHECK_THROWS_WITH(Simulation<2>(pk.particles, box(pk.specimen), config),
                    Catch::Contains("above the critical time step") && Catch::Contains("time.force_dt"));
  {
    config.force_dt = true;
    Simulation<2> sim(pk.particles, box(pk.specimen), config);
    REQUIRE(sim.dt() == 2.0 * critical);
    std::string message;
    try {
      sim.run(kSteps);
    } catch (const RuntimeError& e) {
      message = e.what();
    }
    INFO("stopped at step " << sim.step_count() << ": " << message);
    REQUIRE_FALSE(message.empty());  // it did not run 1e5 steps silently
    CHECK(sim.step_count() < kSteps);
    CHECK(message.find("unstable") != std::string::npos);
    // The energy check fires first: kinetic energy above 10x the energy put in long before it
    // overflows to Inf/NaN (an exponential growth passes 10x in a few steps, 1e308 in hundreds).
    CHECK(message.find("kinetic-energy blow-up") != std::string::npos);
  }
}

TEST_CASE("fjdem run with time.dt = 2x critical and force_dt stops with exit 2 and a message", "[stability][cli]") {
  const std::string base =
      "dimension = 2\n[specimen]\nwidth = 0.008\nheight = 0.016\nexpansion_steps = 200\nmax_relax_steps = 200\n"
      "[loading]\nmode = \"uniaxial\"\n";
  const auto scene = testing::scratch("stability_dt.toml");
  {
    std::ofstream(scene) << base;
  }
  const auto out = testing::scratch("stability_dt.h5");
  const std::string run = std::string(FJDEM_BINARY) + " run " + scene.string() + " --quiet --output " + out.string();
  // The refusal of an oversized dt names the critical time step of this specimen at step 0.
  auto r = testing::run_command(run + " --set time.dt=1.0");
  REQUIRE(r.code == 2);
  std::smatch match;
  REQUIRE(std::regex_search(r.output, match, std::regex("critical time step ([0-9.eE+-]+) s")));
  const double critical = std::stod(match[1]);
  INFO("critical " << critical << " s");
  REQUIRE(critical > 0);
  char dt[64];
  std::snprintf(dt, sizeof dt, "%.17g", 2.0 * critical);
  r = testing::run_command(run + " --set time.dt=" + dt + " --set time.force_dt=true");
  INFO(r.output);
  CHECK(r.code == 2);
  CHECK(r.output.find("unstable") != std::string::npos);
  CHECK(r.output.find("kinetic-energy blow-up") != std::string::npos);
  std::filesystem::remove(out);
}
