// Checkpoints in-process: the file format gives back every value, refuses damaged files, and a
// simulation restored from one goes on bit for bit; the fault scan names particle, step and
// quantity.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "io/checkpoint.hpp"
#include "core/errors.hpp"
#include "core/simulation.hpp"
#include "lab/specimen.hpp"
#include "tests/support.hpp"

using namespace fjdem;
namespace fs = std::filesystem;

namespace {

struct Record {
  double a;
  long b;
  int c[3];
};

// A byte of a file changed in place.
void flip_byte(const fs::path& path, std::uint64_t offset) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(offset));
  char byte = 0;
  f.read(&byte, 1);
  byte = static_cast<char>(byte ^ 0x10);
  f.seekp(static_cast<std::streamoff>(offset));
  f.write(&byte, 1);
}

std::string refusal(const fs::path& path) {
  try {
    CheckpointReader r(path.string());
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// Disks in a rectangle of walls: a 12 x 12 lattice squeezed (overlapping) with random velocities,
// so that contacts slide, break and form and the neighbour list is rebuilt.
Particles<2> squeezed_lattice() {
  std::vector<std::array<double, 3>> x, v;
  std::uint64_t z = 7;
  auto uniform = [&z]() {  // splitmix64, the same on every platform
    z += 0x9e3779b97f4a7c15ULL;
    std::uint64_t r = z;
    r = (r ^ (r >> 30)) * 0xbf58476d1ce4e5b9ULL;
    r = (r ^ (r >> 27)) * 0x94d049bb133111ebULL;
    return static_cast<double>((r ^ (r >> 31)) >> 11) * 0x1.0p-53;
  };
  for (int i = 0; i < 12; ++i)
    for (int j = 0; j < 12; ++j) {
      x.push_back({1.0e-3 + i * 1.95e-3, 1.0e-3 + j * 1.95e-3, 0.0});
      v.push_back({0.2 * (uniform() - 0.5), 0.2 * (uniform() - 0.5), 0.0});
    }
  return testing::make_particles<2>(x, v, 1.0e-3);
}

SimulationConfig lattice_config() {
  SimulationConfig config;
  config.law.modulus = 1e8;
  config.law.friction = 0.3;
  config.local_damping = 0.1;
  config.gravity = {0.0, -9.81, 0.0};
  config.kinetic_energy_factor = 10.0;
  return config;
}

Simulation<2> lattice_simulation() {
  auto walls = container_walls<2>("rectangle", 0.0235, 1.0, 0.0235, 0.3, 0.3);
  walls.wall[kTopPlaten].velocity[1] = -0.05;  // squeezing, so that walls do work
  return Simulation<2>(squeezed_lattice(), walls, lattice_config());
}

template <class View>
std::vector<double> host_values(const View& v) {
  auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), v);
  return std::vector<double>(h.data(), h.data() + h.size());
}

std::string fault_of(Simulation<2>& sim, long steps) {
  try {
    sim.run(steps);
  } catch (const RuntimeError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("a checkpoint gives back every View, scalar, string and record bit for bit", "[checkpoint]") {
  const fs::path path = testing::scratch("roundtrip.ckpt.h5");
  Kokkos::View<double* [3]> vectors("vectors", 5);
  Kokkos::View<int**> states("states", 4, 6);
  Kokkos::View<double***> cube("cube", 2, 3, 4);
  Kokkos::View<long*> steps("steps", 0);  // empty arrays are part of a state too
  auto hv = Kokkos::create_mirror_view(vectors);
  for (int i = 0; i < 5; ++i)
    for (int k = 0; k < 3; ++k) hv(i, k) = std::nextafter(0.1 * i + k, 1.0);  // digits a text format would lose
  Kokkos::deep_copy(vectors, hv);
  Kokkos::deep_copy(states, 3);
  Kokkos::deep_copy(cube, -std::numeric_limits<double>::denorm_min());
  const std::vector<Record> records = {{1.5, -7, {1, 2, 3}}, {-0.0, 1L << 40, {4, 5, 6}}};
  {
    CheckpointWriter w(path.string());
    w.value("time", 1.0 / 3.0);
    w.value("step", 123456789012L);
    w.value("stage", "loading");
    auto g = w.group("state");
    w.view("vectors", vectors);
    w.view("states", states);
    w.view("cube", cube);
    w.view("steps", steps);
    w.records("records", records);
    w.strings("names", {"a", "", "c d"});
    w.commit();
    CHECK_FALSE(fs::exists(path.string() + ".tmp"));
  }
  CheckpointReader r(path.string());
  CHECK(r.real("time") == 1.0 / 3.0);
  CHECK(r.integer("step") == 123456789012L);
  CHECK(r.text("stage") == "loading");
  auto g = r.group("state");
  const auto back = r.view<Kokkos::View<double* [3]>>("vectors", "back");
  CHECK(host_values(back) == host_values(vectors));
  CHECK(host_values(r.view<Kokkos::View<int**>>("states", "s")) == host_values(states));
  CHECK(host_values(r.view<Kokkos::View<double***>>("cube", "c")) == host_values(cube));
  CHECK(r.view<Kokkos::View<long*>>("steps", "t").extent(0) == 0);
  const auto rec = r.records<Record>("records");
  REQUIRE(rec.size() == 2);
  CHECK(rec[1].b == (1L << 40));
  CHECK(std::signbit(rec[1].a));
  CHECK(rec[1].c[2] == 6);
  CHECK(r.strings("names") == std::vector<std::string>{"a", "", "c d"});
  // Asking for the wrong shape or a missing object is a clear error, not a crash.
  Kokkos::View<double* [3]> wrong("wrong", 4);
  CHECK_THROWS_WITH(r.view_into("vectors", wrong), Catch::Contains("/state/vectors") && Catch::Contains("(5, 3)"));
  CHECK_THROWS_WITH(r.real("nothing"), Catch::Contains("no attribute /state/nothing"));
}

TEST_CASE("a truncated, lengthened or byte-flipped checkpoint is refused, naming the file and the fault",
          "[checkpoint]") {
  const fs::path good = testing::scratch("good.ckpt.h5");
  {
    CheckpointWriter w(good.string());
    Kokkos::View<double*> data("data", 20000);
    Kokkos::deep_copy(data, 2.5);
    w.view("data", data);
    w.commit();
  }
  REQUIRE(refusal(good).empty());
  const auto size = fs::file_size(good);
  const fs::path bad = testing::scratch("bad.ckpt.h5");

  fs::copy_file(good, bad, fs::copy_options::overwrite_existing);
  fs::resize_file(bad, size / 2);
  CHECK_THAT(refusal(bad), Catch::Contains(bad.string()) && Catch::Contains("truncated"));
  fs::resize_file(bad, 100);  // shorter than the seal itself
  CHECK_THAT(refusal(bad), Catch::Contains("truncated"));

  fs::copy_file(good, bad, fs::copy_options::overwrite_existing);
  std::ofstream(bad, std::ios::app | std::ios::binary) << "tail";
  CHECK_THAT(refusal(bad), Catch::Contains("changed after it was written"));

  // One changed byte anywhere, in the seal, in HDF5's metadata or in the data, is seen.
  for (std::uint64_t offset : {std::uint64_t{5}, std::uint64_t{600}, size / 3, size / 2, size - 3}) {
    INFO("byte " << offset << " of " << size);
    fs::copy_file(good, bad, fs::copy_options::overwrite_existing);
    flip_byte(bad, offset);
    CHECK_THAT(refusal(bad), Catch::Contains(bad.string()) &&
                                 (Catch::Contains("checksum mismatch") || Catch::Contains("seal")));
  }
  CHECK_THAT(refusal(testing::scratch("absent.ckpt.h5")), Catch::Contains("no such file"));
}

TEST_CASE("a checkpoint never committed leaves no file, and the previous one whole", "[checkpoint]") {
  const fs::path path = testing::scratch("kept.ckpt.h5");
  {
    CheckpointWriter w(path.string());
    w.value("generation", 1);
    w.commit();
  }
  const auto before = fs::file_size(path);
  {
    CheckpointWriter w(path.string());  // interrupted: an error between open and commit
    w.value("generation", 2);
    Kokkos::View<double*> data("data", 1000);
    w.view("data", data);
  }
  CHECK_FALSE(fs::exists(path.string() + ".tmp"));
  CHECK(fs::file_size(path) == before);
  CheckpointReader r(path.string());
  CHECK(r.integer("generation") == 1);
}

TEST_CASE("a simulation restored from a checkpoint goes on bit for bit like the one it was taken from",
          "[checkpoint]") {
  Simulation<2> original = lattice_simulation();
  original.run(300);
  const fs::path path = testing::scratch("simulation.ckpt.h5");
  {
    CheckpointWriter w(path.string());
    original.save_state(w);
    w.commit();
  }
  Simulation<2> restored = lattice_simulation();  // built afresh, then overwritten
  {
    CheckpointReader r(path.string());
    restored.load_state(r);
  }
  REQUIRE(restored.step_count() == 300);
  const int rebuilds_before = original.neighbors().rebuilds();
  for (int chunk = 0; chunk < 4; ++chunk) {
    original.run(150);
    restored.run(150);
    // Servo-style control between steps, from what each simulation measures itself.
    for (auto* sim : {&original, &restored})
      sim->walls().wall[kTopPlaten].velocity[1] = -0.05 - 1e-9 * sim->wall_loads()[kTopPlaten].normal_force;
  }
  REQUIRE(original.neighbors().rebuilds() > rebuilds_before);  // the list was rebuilt after the checkpoint
  // Identical state and identical operations in the same order: equal to the last bit.
  CHECK(host_values(restored.particles().x) == host_values(original.particles().x));
  CHECK(host_values(restored.particles().v) == host_values(original.particles().v));
  CHECK(host_values(restored.particles().omega) == host_values(original.particles().omega));
  CHECK(host_values(restored.contacts().shear_force) == host_values(original.contacts().shear_force));
  CHECK(restored.neighbors().rebuilds() == original.neighbors().rebuilds());
  CHECK(restored.time() == original.time());
  CHECK(restored.dt() == original.dt());
  CHECK(restored.energy().wall_work == original.energy().wall_work);
  CHECK(restored.energy().damping == original.energy().damping);
}

TEST_CASE("a NaN velocity stops the run within one check interval, naming the particle, the step and the quantity",
          "[faults]") {
  Simulation<2> sim = lattice_simulation();
  sim.run(5);
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), sim.particles().v);
  v(77, 1) = std::numeric_limits<double>::quiet_NaN();
  Kokkos::deep_copy(sim.particles().v, v);
  const std::string message = fault_of(sim, 100);
  INFO(message);
  // The NaN velocity moves particle 77 to a NaN position in the next step; its neighbours get
  // NaN forces, but the scan reports positions first, which points at the particle it began with.
  CHECK_THAT(message, Catch::Contains("particle 77") && Catch::Contains("not finite"));
  CHECK(sim.step_count() <= 5 + sim.config().fault_check_interval);
  // Found within the step it arose in, by the rebuild its NaN position forces (the step count
  // stays at the steps completed), or else by the check at the end of a step.
  const std::string found = "during step " + std::to_string(sim.step_count() + 1) + " ";
  CHECK_THAT(message, Catch::Contains(found) || Catch::Contains("at step " + std::to_string(sim.step_count()) + " "));
}

TEST_CASE("a particle leaving the specimen's region is reported with its id, step and position", "[faults]") {
  auto walls = container_walls<2>("rectangle", 0.0235, 1.0, 0.0235, 0.3, 0.3);
  walls.count = 0;  // no walls: nothing holds the particles in
  SimulationConfig config = lattice_config();
  config.bounds_lo = {-0.01, -0.01, 0.0};
  config.bounds_hi = {0.035, 0.035, 0.0};
  Particles<2> p = squeezed_lattice();
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
  v(143, 0) = 2000.0;  // m/s: the last particle leaves within a few tens of steps
  Kokkos::deep_copy(p.v, v);
  Simulation<2> sim(p, walls, config);
  const std::string message = fault_of(sim, 2000);
  INFO(message);
  CHECK_THAT(message, Catch::Contains("particle 143") && Catch::Contains("left the specimen's bounding region"));
  // Within the step it left in (a rebuild's check), or at the check after it.
  const std::string found = "during step " + std::to_string(sim.step_count() + 1) + " ";
  CHECK_THAT(message, Catch::Contains(found) || Catch::Contains("at step " + std::to_string(sim.step_count()) + " "));
}

TEST_CASE("a time step forced above the critical one is caught as a kinetic-energy blow-up while finite",
          "[faults]") {
  SimulationConfig config = lattice_config();
  config.gravity = {0.0, 0.0, 0.0};
  Simulation<2> probe = lattice_simulation();
  config.fixed_dt = 4.0 * probe.critical_dt();  // explicit integration is unstable above 2/omega
  config.force_dt = true;
  config.local_damping = 0.0;
  config.fault_check_interval = 1;
  auto walls = container_walls<2>("rectangle", 0.0235, 1.0, 0.0235, 0.3, 0.3);
  Simulation<2> sim(squeezed_lattice(), walls, config);
  const std::string message = fault_of(sim, 5000);
  INFO(message);
  CHECK_THAT(message, Catch::Contains("kinetic-energy blow-up") && Catch::Contains("fastest: particle"));
  const auto x = host_values(sim.particles().x);
  for (double c : x) REQUIRE(std::isfinite(c));  // caught while the state is still finite
}
