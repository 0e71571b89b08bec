// Stiff and extreme cases (issue 7, docs/stability.md): the automatic time step keeps the energy
// of an unloaded, undamped packing bounded, or the run refuses to start; a forced time step of
// twice the critical one is caught by the run's own fault checks and stopped with a message: by
// the kinetic-energy check when frictionless and undamped, by the energy-balance check when
// friction and damping absorb the energy it makes (docs/stability.md, Defects found and fixed).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <random>
#include <string>

#include "core/errors.hpp"
#include "lab/packing.hpp"
#include "core/simulation.hpp"
#include "lab/specimen.hpp"

using namespace fjdem;

namespace {

// A small 2D packing, 12 x 24 mean radii (77 disks at the default radius ratio): small
// enough for 1e5 steps in a couple of seconds on Serial.
Scene small_scene(double mean_radius) {
  Scene s;
  s.seed = 11;
  s.specimen.mean_radius = mean_radius;
  s.specimen.width = 12 * mean_radius;
  s.specimen.height = 24 * mean_radius;
  s.specimen.expansion_steps = 1000;
  s.specimen.max_relax_steps = 4000;
  // Frictionless: kinetic + elastic energy is conserved exactly, so any growth is the
  // integrator's (friction would dissipate it and hide a slow growth).
  s.material.friction = 0.0;
  return s;
}

// Undamped: any growth of the energy is made by the integrator, none is hidden by damping.
SimulationConfig undamped_config(const Scene& s) {
  SimulationConfig c;
  c.law.modulus = s.material.effective_modulus;
  c.law.stiffness_ratio = s.material.stiffness_ratio;
  c.law.radius_multiplier = s.material.radius_multiplier;
  c.law.friction = s.material.friction;
  c.local_damping = 0.0;
  c.safety = s.time.safety;
  c.fixed_dt = s.time.dt;
  c.force_dt = s.time.force_dt;
  c.kinetic_energy_factor = 10.0;  // the laboratory's default fault checks stay on: a healthy
  c.energy_error_limit = s.faults.energy_error_limit;  // run must never trip them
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
  double max_stored = 0;  // largest kinetic + elastic / initial over the samples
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
    o.max_stored = std::max(o.max_stored, e.stored() / initial);
  }
  o.steps = sim.step_count();
  o.end_stored = sim.energy().stored() / initial;
  o.rebuilds = sim.neighbors().rebuilds();
  return o;
}

// How much the stored energy may grow. Frictionless and undamped, kinetic + elastic energy is
// conserved exactly, but each contact that starts or ends between two steps costs an energy error
// of order (w dt)^2 of its energy, which at the default safety 0.8 adds up to a slow, saturating
// gain: measured 1 % to 14 % over 1e5 steps on these packings, 0.65 % at safety 0.4 (the last
// test case; docs/stability.md). An instability is exponential: at 2x the critical step the
// kinetic energy passes 10x the initial energy within 2e4 steps (the 2x test case below). 25 %
// is above the discretisation gain and far below a blow-up.
constexpr double kGrowthTolerance = 0.25;

// How far the balance residual may drift where contacts stick, slide and open (the shear springs
// store energy and lose it at the opening). The opening is booked exactly for the step the force
// falls to zero, so what is left is the same time-discretisation error as in the frictionless runs:
// about (w dt)^2 of a contact's energy each time one starts or ends between two steps, but on an
// energy that decays. Measured 0.9 % to 2.1 % of the initial energy over 2.5e4 steps (kappa = 1,
// 2.5, 10 sticking; docs/stability.md), against 87 % to 99.9 % with the opening loss unbooked;
// 5 % is the frictionless packings' discretisation error over the same steps (the last test case)
// and 20 times below the loss that was missing.
constexpr double kFrictionalResidualTolerance = 0.05;

void require_bounded(const Outcome& o, long steps, bool expect_rebuilds = true,
                     double residual_tolerance = kGrowthTolerance) {
  // FJDEM_STABILITY_REPORT=1 prints the measured numbers of every case (docs/stability.md).
  if (std::getenv("FJDEM_STABILITY_REPORT"))
    std::printf("stability: dt %.4g s, critical %.4g s, steps %ld, max stored/initial %.4f, max |error|/initial %.3g, "
                "stored end/initial %.6f, rebuilds %ld\n",
                o.dt, o.critical, o.steps, o.max_stored, o.max_error, o.end_stored, o.rebuilds);
  INFO("dt " << o.dt << " s, critical " << o.critical << " s, steps " << o.steps << ", max stored/initial "
             << o.max_stored << ", max |error|/initial " << o.max_error << ", stored at end / initial " << o.end_stored
             << ", rebuilds " << o.rebuilds);
  REQUIRE(o.steps == steps);
  CHECK(o.max_stored < 1.0 + kGrowthTolerance);
  // The balance residual (stored + losses - initial): every loss is booked, so what is left is
  // the integrator's error.
  CHECK(o.max_error < residual_tolerance);
  // Contacts were made and lost (the list was rebuilt): not a frozen lattice.
  if (expect_rebuilds) CHECK(o.rebuilds > 1);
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

// Steps of the long runs. Serial and OpenMP give the same trajectories bit for bit (docs/model.md),
// so the full 1e5 steps run on Serial and a fifth of them elsewhere, where on 77 disks the
// kernel-launch and barrier cost of threads makes each step several times dearer (OpenMP, 2
// threads on a shared 2-core machine: 6 to 14 x Serial, docs/stability.md).
const long kSteps =
    std::string(Kokkos::DefaultExecutionSpace::name()) == "Serial" ? 100000 : 20000;

}  // namespace

TEST_CASE("E* = 100 GPa with 0.1 mm disks: the automatic time step keeps the energy bounded over 1e5 steps (Serial)",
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
  double previous_critical = 0;
  for (double kappa : {1.0, 2.5, 10.0}) {
    INFO("kappa " << kappa);
    Scene scene = small_scene(0.42e-3);
    scene.material.stiffness_ratio = kappa;
    scene.material.friction = 1e3;  // contacts stick: the shear springs (ks = kn / kappa) store and return energy
    Packed pk = pack(scene);
    shake(pk.particles, 1e-3 * wave_speed(scene), 2);
    Simulation<2> sim(pk.particles, box(pk.specimen), undamped_config(scene));
    // The packing is frictionless, hence the same for every kappa; stiffer shear springs (smaller
    // kappa) can only lower the rotational limit sqrt(I / sum(ks R^2 + bending)), never raise it.
    CHECK(sim.critical_dt() >= previous_critical);
    previous_critical = sim.critical_dt();
    require_bounded(run_unloaded(sim, kSteps / 4), kSteps / 4, true, kFrictionalResidualTolerance);
  }
}

TEST_CASE("kappa = 10 with the default friction 0.3: the balance closes while contacts slide and open", "[stability]") {
  Scene scene = small_scene(0.42e-3);
  scene.material.stiffness_ratio = 10.0;
  scene.material.friction = Scene{}.material.friction;
  Packed pk = pack(scene);
  shake(pk.particles, 1e-3 * wave_speed(scene), 2);
  Simulation<2> sim(pk.particles, box(pk.specimen), undamped_config(scene));
  require_bounded(run_unloaded(sim, kSteps / 4), kSteps / 4, true, kFrictionalResidualTolerance);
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
  // Jammed at 3 % overlap, the disks rattle in their cages: no neighbour-list rebuild is due.
  require_bounded(run_unloaded(sim, kSteps), kSteps, false);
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
    // With the light disk, 5e4 steps are 3e-5 s: too short for the others to move half a skin.
    require_bounded(run_unloaded(sim, kSteps / 2), kSteps / 2, factor > 1);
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
  if (std::getenv("FJDEM_STABILITY_REPORT"))
    std::printf("stability: 10 m/s: steps %ld, dt %.4g s, wall work %.4g J, error/wall work %.3g, peak stress %.4g Pa\n",
                steps, sim.dt(), e.wall_work, e.error() / e.wall_work, peak);
  REQUIRE(e.wall_work > 0);
  CHECK(peak > 0);
  // The trapezoid rule on the wall power and Verlet's kinetic energy are O(dt^2) accurate; at
  // 10 m/s a platen moves 0.8 % of a radius per step, and 1 % still separates a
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
    config.energy_error_limit = 0.0;  // the kinetic check alone; the energy check is tested below
    Simulation<2> sim(pk.particles, box(pk.specimen), config);
    REQUIRE(sim.dt() == 2.0 * critical);
    std::string message;
    try {
      sim.run(100000);
    } catch (const RuntimeError& e) {
      message = e.what();
    }
    INFO("stopped at step " << sim.step_count() << ": " << message);
    if (std::getenv("FJDEM_STABILITY_REPORT"))
      std::printf("stability: 2x critical: stopped at step %ld: %s\n", sim.step_count(), message.c_str());
    REQUIRE_FALSE(message.empty());  // it did not run 1e5 steps silently
    CHECK(sim.step_count() < 100000);
    CHECK(message.find("unstable") != std::string::npos);
    // The energy check fires first: the kinetic energy passes 10x the energy put in while every
    // value is still finite (measured: at step 16610; an exponential growth needs hundreds of
    // steps more to overflow to Inf/NaN).
    CHECK(message.find("kinetic-energy blow-up") != std::string::npos);
  }
}

TEST_CASE("the energy gain at safety 0.8 is time-discretisation error: halving dt cuts it by more than half",
          "[stability]") {
  Scene scene = small_scene(0.42e-3);
  Packed pk = pack(scene);  // one packing, run twice from the same state
  double gain[2];
  int k = 0;
  for (double safety : {0.8, 0.4}) {
    Particles<2> q(pk.particles.count);
    Kokkos::deep_copy(q.x, pk.particles.x);
    Kokkos::deep_copy(q.radius, pk.particles.radius);
    Kokkos::deep_copy(q.mass, pk.particles.mass);
    Kokkos::deep_copy(q.inertia, pk.particles.inertia);
    shake(q, 1e-3 * wave_speed(scene), 7);
    SimulationConfig config = undamped_config(scene);
    config.safety = safety;
    Simulation<2> sim(q, box(pk.specimen), config);
    const Outcome o = run_unloaded(sim, kSteps / 2);
    INFO("safety " << safety);
    require_bounded(o, kSteps / 2);
    gain[k++] = std::max(std::fabs(o.max_stored - 1.0), std::fabs(o.end_stored - 1.0));
  }
  INFO("largest |stored / initial - 1|: " << gain[0] << " at safety 0.8, " << gain[1] << " at 0.4");
  // A discretisation error falls at least in proportion to dt when dt halves (an O(dt^2) one by
  // 4); measured 5.3 % -> 0.65 %, a factor 8 (docs/stability.md). A slow instability would not
  // shrink like that. 2 % is three times the value measured at 0.4.
  CHECK(gain[1] < 0.5 * gain[0]);
  CHECK(gain[1] < 0.02);
}


TEST_CASE("a forced time step of 2x and 3x the critical one is stopped by the energy-balance check although friction "
          "and damping absorb the energy it makes",
          "[stability]") {
  // Friction and local damping book the energy an unstable integration makes as losses, so the
  // kinetic energy stays small (docs/stability.md, D2). 2x the critical step is unstable on the
  // jammed 100 MPa packing (coordination 4); the 0.1 MPa packing's loose contacts keep its real
  // frequencies far below the engine's conservative bound, and it runs stably at 2x and 3x.
  Scene scene = small_scene(0.42e-3);
  scene.material.effective_modulus = 10e9;
  scene.specimen.locked_in_stress = 100e6;
  scene.material.friction = 0.3;  // the shipped defaults of friction and local damping
  Packed pk = pack(scene);
  shake(pk.particles, 1e-3 * wave_speed(scene), 6);
  SimulationConfig config = undamped_config(scene);
  config.local_damping = scene.damping.local;
  REQUIRE(config.local_damping == 0.7);
  REQUIRE(config.energy_error_limit == Scene{}.faults.energy_error_limit);
  const double critical = Simulation<2>(pk.particles, box(pk.specimen), config).critical_dt();
  config.force_dt = true;
  for (double factor : {2.0, 3.0}) {
    INFO(factor << " x critical");
    config.fixed_dt = factor * critical;
    {
      // Without the energy check nothing stops it: the kinetic energy stays below 10x the energy put in.
      SimulationConfig unchecked = config;
      unchecked.energy_error_limit = 0.0;
      Simulation<2> sim(copy_of(pk.particles), box(pk.specimen), unchecked);
      CHECK_NOTHROW(sim.run(2000));
      const auto e = sim.energy();
      INFO("unchecked, 2000 steps: residual / initial " << e.error() / e.initial << ", kinetic / initial "
                                                        << e.kinetic / e.initial);
      if (std::getenv("FJDEM_STABILITY_REPORT"))
        std::printf("stability: %gx critical unchecked, 2000 steps: residual/initial %.3g, kinetic/initial %.3g\n",
                    factor, e.error() / e.initial, e.kinetic / e.initial);
      CHECK(std::fabs(e.error()) > 10.0 * e.initial);  // yet the balance is far off
    }
    Simulation<2> sim(copy_of(pk.particles), box(pk.specimen), config);
    std::string message;
    try {
      sim.run(20000);
    } catch (const RuntimeError& e) {
      message = e.what();
    }
    INFO("stopped at step " << sim.step_count() << ": " << message);
    if (std::getenv("FJDEM_STABILITY_REPORT"))
      std::printf("stability: %gx critical, friction 0.3, damping 0.7: stopped at step %ld: %s\n", factor,
                  sim.step_count(), message.c_str());
    REQUIRE_FALSE(message.empty());
    CHECK_THAT(message, Catch::Contains("energy-balance error") && Catch::Contains("faults.energy_error_limit = 0.5") &&
                            Catch::Contains("unstable") && Catch::Contains("at step " + std::to_string(sim.step_count())));
    // Within a few check intervals: measured at step 50 (2x) and 10 (3x).
    CHECK(sim.step_count() <= 100);
  }
}

