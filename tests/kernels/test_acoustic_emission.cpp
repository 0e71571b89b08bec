// Acoustic-emission events (spec: acoustic-emission.md, What must be tested): the merging rules
// on hand-built crack sequences, the moment tensor of hand-set force changes, and two bonded
// specimens broken on purpose: a chain in tension (R = +42.86 along the chain) and a block whose
// central joint slips in shear under compression (|R| well below 30).
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

#include "analysis/ae_catalogue.hpp"
#include "core/simulation.hpp"
#include "io/checkpoint.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

constexpr double kR = 1e-3;  // particle radius, m

// Particles, their contacts and a crack buffer written by hand: what the AE kernels read.
struct HandBuilt {
  Particles<2> p;
  ContactStore<2> cs;
  CrackBuffer<2> cb{256};
  std::vector<std::array<double, 3>> x;

  explicit HandBuilt(const std::vector<std::array<double, 3>>& centres)
      : p(fjdem::testing::make_particles<2>(centres, std::vector<std::array<double, 3>>(centres.size(), {0, 0, 0}), kR)),
        x(centres) {
    NeighborSearch<2> search(0.05 * kR, 0.0);
    search.build(p, cs);
    remap_contact_history(cs);
    Kokkos::deep_copy(cs.force_on_second, 0.0);
  }

  int contact(int a, int b) const {
    auto first = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cs.first);
    auto second = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cs.second);
    for (int c = 0; c < cs.count; ++c)
      if (first(c) == std::min(a, b) && second(c) == std::max(a, b)) return c;
    FAIL("no contact between " << a << " and " << b);
    return -1;
  }

  // Sets the force particle `from` exerts on particle `to`.
  void set_force(int from, int to, double fx, double fy) {
    const int c = contact(from, to);
    auto f = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cs.force_on_second);
    const double sign = from < to ? 1.0 : -1.0;  // force_on_second is what `first` exerts on `second`
    f(c, 0) = sign * fx;
    f(c, 1) = sign * fy;
    Kokkos::deep_copy(cs.force_on_second, f);
  }

  struct CrackSpec {
    int first, second, element, type;
    double x, y;
  };
  // Appends cracks of one step to the buffer, in the order given.
  void add_cracks(long step, const std::vector<CrackSpec>& cracks) {
    auto count = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cb.count);
    auto st = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cb.step);
    auto time = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cb.time);
    auto type = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cb.type);
    auto pos = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cb.position);
    auto where = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), cb.where);
    for (const auto& c : cracks) {
      const int slot = count()++;
      st(slot) = step;
      time(slot) = step * 1e-7;
      type(slot) = c.type;
      pos(slot, 0) = c.x;
      pos(slot, 1) = c.y;
      where(slot, 0) = c.first;
      where(slot, 1) = c.second;
      where(slot, 2) = c.element;
    }
    Kokkos::deep_copy(cb.count, count);
    Kokkos::deep_copy(cb.step, st);
    Kokkos::deep_copy(cb.time, time);
    Kokkos::deep_copy(cb.type, type);
    Kokkos::deep_copy(cb.position, pos);
    Kokkos::deep_copy(cb.where, where);
  }
};

// A row of touching disks along x.
std::vector<std::array<double, 3>> row_of(int n) {
  std::vector<std::array<double, 3>> x;
  for (int i = 0; i < n; ++i) x.push_back({2 * kR * i, 0, 0});
  return x;
}

// Runs the AE over steps [from, to], with new cracks given per step, and drains everything.
struct Runner {
  HandBuilt& h;
  AcousticEmission<2> ae;
  Runner(HandBuilt& hb, const AeParams& params) : h(hb), ae(params, hb.cb.capacity) {}
  void step(long s, const std::vector<HandBuilt::CrackSpec>& cracks = {}) {
    if (!cracks.empty()) h.add_cracks(s, cracks);
    ae.after_forces(h.p, h.cs, h.cb, !cracks.empty(), s, s * 1e-7, 1e-7);
  }
  void steps(long from, long to) {
    for (long s = from; s <= to; ++s) step(s);
  }
  std::vector<AeEventRecord> all() { return ae.drain(true); }
};

HandBuilt::CrackSpec crack(int a, int b, double x_mm, double y_mm = 0.0, int type = kTensionCrack, int element = 0) {
  return {a, b, element, type, x_mm * 1e-3, y_mm * 1e-3};
}

int cracks_of(const AeEventRecord& e) { return e.tension_cracks + e.shear_cracks; }

}  // namespace

TEST_CASE("a crack within r_merge of an open event joins it; one beyond starts a new event", "[ae][merge]") {
  HandBuilt h(row_of(12));
  AeParams params;  // r_merge = 6 R = 6 mm
  {
    Runner r(h, params);
    r.step(10, {crack(0, 1, 1.0)});
    r.step(20, {crack(2, 3, 5.0)});  // 4 mm from the centre
    const auto events = r.all();
    REQUIRE(events.size() == 1);
    CHECK(cracks_of(events[0]) == 2);
    CHECK(events[0].sources == 4);
    CHECK(events[0].centre[0] == Approx(3e-3));  // the mean of the crack positions
  }
  HandBuilt g(row_of(12));
  Runner r(g, params);
  r.step(10, {crack(0, 1, 1.0)});
  r.step(20, {crack(4, 5, 7.5)});  // 6.5 mm away
  const auto events = r.all();
  REQUIRE(events.size() == 2);
  CHECK(events[0].id == 0);
  CHECK(events[1].id == 1);
}

TEST_CASE("r_merge is the factor times the larger radius of the crack's two particles", "[ae][merge]") {
  HandBuilt h(row_of(12));
  auto radius = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), h.p.radius);
  radius(5) = 2 * kR;  // only the radius enters the merge: positions and contacts stay as built
  Kokkos::deep_copy(h.p.radius, radius);
  Runner r(h, AeParams{});
  r.step(10, {crack(0, 1, 1.0)});
  r.step(11, {crack(4, 5, 10.0)});  // 9 mm: within 6 x 2 mm, not within 6 x 1 mm
  r.step(12, {crack(8, 9, 21.0)});  // 10 mm from the centre (5.5 mm) and R = 1 mm: new
  const auto events = r.all();
  REQUIRE(events.size() == 2);
  CHECK(cracks_of(events[0]) == 2);
  CHECK(cracks_of(events[1]) == 1);
}

TEST_CASE("an event closes D steps after its last crack, and each joining crack restarts the window", "[ae][merge]") {
  AeParams params;
  params.duration_steps = 40;
  SECTION("39 steps later the crack joins, 40 steps later it starts a new event") {
    for (long later : {39L, 40L}) {
      HandBuilt h(row_of(6));
      Runner r(h, params);
      r.step(10, {crack(0, 1, 1.0)});
      r.steps(11, 10 + later - 1);
      r.step(10 + later, {crack(0, 1, 1.0, 0.0, kTensionCrack, 1)});
      CHECK(r.all().size() == (later < 40 ? 1u : 2u));
    }
  }
  SECTION("a chain of cracks 35 steps apart stays one event") {
    HandBuilt h(row_of(6));
    Runner r(h, params);
    r.step(10, {crack(0, 1, 1.0)});
    r.step(45, {crack(1, 2, 2.0)});
    r.step(80, {crack(2, 3, 3.0)});  // 70 steps after the first crack
    const auto events = r.all();
    REQUIRE(events.size() == 1);
    CHECK(cracks_of(events[0]) == 3);
    CHECK(events[0].first_step == 10);
    CHECK(events[0].last_crack_step == 80);
  }
  SECTION("the window closes by itself: drained once D steps have passed, without a new crack") {
    HandBuilt h(row_of(6));
    Runner r(h, params);
    r.step(10, {crack(0, 1, 1.0)});
    r.steps(11, 49);
    CHECK(r.ae.drain(false).empty());  // still open at step 49
    r.step(50);
    CHECK(r.ae.drain(false).size() == 1);
  }
}

TEST_CASE("an event window from the S-wave travel time across r_merge", "[ae][merge]") {
  AeParams params;
  params.s_wave_speed = 1100.0;  // r_merge / (v dt) = 6 mm / (1100 m/s x 1e-7 s) = 54.5: 55 steps
  HandBuilt h(row_of(6));
  Runner r(h, params);
  r.step(10, {crack(0, 1, 1.0)});
  r.steps(11, 63);
  r.step(64, {crack(1, 2, 2.0)});  // 54 steps later: joins
  r.steps(65, 118);
  r.step(119, {crack(2, 3, 3.0)});  // 55 steps later: new
  const auto events = r.all();
  REQUIRE(events.size() == 2);
  CHECK(cracks_of(events[0]) == 2);
}

TEST_CASE("a crack within reach of two open events joins the one with the nearer centre", "[ae][merge]") {
  for (double x : {4.0, 6.0}) {
    HandBuilt h(row_of(12));
    Runner r(h, AeParams{});
    r.step(10, {crack(0, 1, 1.0), crack(5, 6, 9.0)});  // 8 mm apart: two events
    r.step(11, {crack(3, 4, x)});  // within 6 mm of both centres
    const auto events = r.all();
    REQUIRE(events.size() == 2);
    const int nearer = x < 5.0 ? 0 : 1;
    CHECK(cracks_of(events[nearer]) == 2);
    CHECK(cracks_of(events[1 - nearer]) == 1);
  }
}

TEST_CASE("the cracks of one step merge in (first, second, element) order whatever their buffer order", "[ae][merge]") {
  // In key order: 0 mm (new), 5 mm (joins, centre 2.5 mm), 10 mm (7.5 mm away: new). Merged from
  // the other end the same cracks would give {10, 5} and {0}.
  const std::vector<HandBuilt::CrackSpec> in_order = {crack(0, 1, 0.0), crack(2, 3, 5.0), crack(4, 5, 10.0)};
  std::vector<std::vector<HandBuilt::CrackSpec>> orders = {in_order, {in_order[2], in_order[0], in_order[1]},
                                                          {in_order[2], in_order[1], in_order[0]}};
  for (const auto& order : orders) {
    HandBuilt h(row_of(8));
    Runner r(h, AeParams{});
    r.step(3, order);
    const auto events = r.all();
    REQUIRE(events.size() == 2);
    CHECK(cracks_of(events[0]) == 2);
    CHECK(events[0].centre[0] == Approx(2.5e-3));
    CHECK(events[1].centre[0] == Approx(10e-3));
  }
}

TEST_CASE("more events than the capacity stop the run with a clear error", "[ae][merge]") {
  HandBuilt h(row_of(12));
  AeParams params;
  params.event_capacity = 2;
  Runner r(h, params);
  r.step(1, {crack(0, 1, 0.0), crack(4, 5, 10.0), crack(8, 9, 20.0)});
  CHECK_THROWS_WITH(r.ae.drain(false), Catch::Contains("acoustic_emission.event_capacity = 2"));
}

namespace {

// 17 cracks at one point (34 source particles), then one more that joins them (36), with the
// forces changed between: one event, whatever room the store starts with. With `checkpoint`, the
// store is saved after the first step and the rest runs on a store restored from it.
std::vector<AeEventRecord> one_large_event(int initial_sources, const std::string& checkpoint = "") {
  auto forces = [](HandBuilt& h, double scale) {
    for (int k = 0; k + 1 < 40; ++k) h.set_force(k, k + 1, scale * (1.0 + k), 0.5 - scale * k);
  };
  std::vector<HandBuilt::CrackSpec> many;
  for (int k = 0; k < 17; ++k) many.push_back(crack(2 * k, 2 * k + 1, 1.0 + 0.01 * k));
  AeParams params;
  params.initial_sources = initial_sources;
  HandBuilt h(row_of(40));
  forces(h, 1.0);
  Runner r(h, params);
  r.step(1, many);
  if (checkpoint.empty()) {
    forces(h, -0.25);
    r.step(2, {crack(34, 35, 1.0)});
    r.step(3);
    return r.all();
  }
  {
    CheckpointWriter w(checkpoint);
    {
      auto group = w.group("acoustic_emission");
      r.ae.save_checkpoint(w);
    }
    w.commit();
  }
  Runner restarted(h, params);  // the same particles and crack buffer, the events from the file
  {
    CheckpointReader reader(checkpoint);
    auto group = reader.group("acoustic_emission");
    CHECK(reader.shape("source").at(1) >= 34);  // the grown store was saved as it was
    restarted.ae.load_checkpoint(reader);
  }
  forces(h, -0.25);
  restarted.step(2, {crack(34, 35, 1.0)});
  restarted.step(3);
  return restarted.all();
}

}  // namespace

TEST_CASE("an event that needs more source particles than the store holds gets them: the store grows and the "
          "catalogue does not depend on its initial room",
          "[ae][merge]") {
  const auto reference = one_large_event(64);  // never grows
  REQUIRE(reference.size() == 1);
  CHECK(reference[0].sources == 36);
  CHECK(cracks_of(reference[0]) == 18);
  CHECK(reference[0].last_crack_step == 2);
  CHECK(reference[0].m0 > 0.0);
  const std::string grown_file = fjdem::testing::scratch("ae_grown.ckpt.h5").string();
  // 32 grows once within step 1 (to 64); 2 grows four times; the restored store grows on load.
  for (const auto& events : {one_large_event(kAeInitialSources), one_large_event(2), one_large_event(2, grown_file)}) {
    REQUIRE(events.size() == 1);
    const AeEventRecord &a = events[0], &b = reference[0];
    CHECK(a.sources == b.sources);
    CHECK(a.tension_cracks == b.tension_cracks);
    CHECK(a.peak_step == b.peak_step);
    CHECK(a.m0 == b.m0);  // the same sums in the same order: to the bit
    for (int q = 0; q < kAeTensorSize; ++q) CHECK(a.tensor[q] == b.tensor[q]);
    for (int q = 0; q < 3; ++q) CHECK(a.centre[q] == b.centre[q]);
  }
}

TEST_CASE("a checkpoint of the event store holds one row per slot in use, and the events restored from it go on as "
          "in the uninterrupted run",
          "[ae][checkpoint]") {
  // Events A (slot 0), B (1), C (2); A and B drained, so slots 0 and 1 return to the free list
  // in that order; D takes slot 1. At the checkpoint D is open and C closed but not drained;
  // after it a crack joins D and E takes slot 0.
  auto cracks_at = [](long s) -> std::vector<HandBuilt::CrackSpec> {
    if (s == 10) return {crack(0, 1, 1.0)};
    if (s == 12) return {crack(6, 7, 13.0)};
    if (s == 14) return {crack(12, 13, 25.0)};
    if (s == 60) return {crack(0, 1, 1.0, 0.0, kTensionCrack, 1)};
    if (s == 70) return {crack(2, 3, 5.0, 0.0, kShearCrack)};
    if (s == 80) return {crack(14, 15, 29.0)};
    return {};
  };
  // Forces before the first crack (the reference forces) and changes after it (the tensors).
  auto forces_at = [](HandBuilt& h, long s) {
    if (s == 5)
      for (int i = 0; i < 15; ++i) h.set_force(i, i + 1, 0.1 * (i + 1), 0.01 * i);
    if (s == 30 || s == 65 || s == 90)
      for (int i = 0; i < 15; ++i) h.set_force(i, i + 1, 0.3 * (i + 1) + 1e-3 * s, -0.02 * i);
  };
  constexpr long kCheckpointStep = 60, kLastStep = 130;
  const auto path = fjdem::testing::scratch("ae_store.ckpt.h5");
  const AeParams params;  // event_capacity 1,024

  HandBuilt h(row_of(16));
  Runner uninterrupted(h, params);
  std::vector<AeEventRecord> drained;
  for (long s = 1; s <= kLastStep; ++s) {
    forces_at(h, s);
    uninterrupted.step(s, cracks_at(s));
    if (s == 53) drained = uninterrupted.ae.drain(false);
    if (s == kCheckpointStep) {
      CheckpointWriter w(path.string());
      {
        auto group = w.group("acoustic_emission");
        uninterrupted.ae.save_checkpoint(w);
      }
      w.commit();
    }
  }
  REQUIRE(drained.size() == 2);  // A and B
  const auto expected = uninterrupted.all();
  REQUIRE(expected.size() == 3);  // C, D, E

  HandBuilt g(row_of(16));  // the same particles and crack buffer, the events from the checkpoint
  for (long s = 1; s <= kCheckpointStep; ++s) {
    forces_at(g, s);
    const auto cracks = cracks_at(s);
    if (!cracks.empty()) g.add_cracks(s, cracks);
  }
  Runner restarted(g, params);
  {
    CheckpointReader r(path.string());
    auto group = r.group("acoustic_emission");
    CHECK(r.shape("active_list") == std::vector<std::uint64_t>{1});    // D
    CHECK(r.shape("finished_list") == std::vector<std::uint64_t>{1});  // C
    CHECK(r.shape("id") == std::vector<std::uint64_t>{2});
    CHECK(r.shape("reference_force") ==
          std::vector<std::uint64_t>{2, kAeInitialSources * kAeMaxPartners<2>, 2});
    restarted.ae.load_checkpoint(r);
  }
  for (long s = kCheckpointStep + 1; s <= kLastStep; ++s) {
    forces_at(g, s);
    restarted.step(s, cracks_at(s));
  }
  const auto events = restarted.all();
  CHECK(restarted.ae.peak_held() == uninterrupted.ae.peak_held());
  REQUIRE(events.size() == expected.size());
  for (std::size_t k = 0; k < events.size(); ++k) {
    INFO("event " << expected[k].id);
    const AeEventRecord &a = events[k], &b = expected[k];
    CHECK(a.id == b.id);
    CHECK(a.first_step == b.first_step);
    CHECK(a.last_crack_step == b.last_crack_step);
    CHECK(a.peak_step == b.peak_step);
    CHECK(a.first_time == b.first_time);
    CHECK(a.peak_time == b.peak_time);
    CHECK(a.tension_cracks == b.tension_cracks);
    CHECK(a.shear_cracks == b.shear_cracks);
    CHECK(a.sources == b.sources);
    CHECK(a.m0 == b.m0);  // to the bit: the same sums in the same order
    CHECK(a.m0 > 0.0);
    for (int q = 0; q < 3; ++q) CHECK(a.centre[q] == b.centre[q]);
    for (int q = 0; q < kAeTensorSize; ++q) CHECK(a.tensor[q] == b.tensor[q]);
  }
}

TEST_CASE("an opening crack, whose particles push on their neighbours, has a positive trace", "[ae][tensor]") {
  // L=0, a=1 | b=2, R=3: after the crack a pushes L towards -x and b pushes R towards +x.
  for (double sign : {1.0, -1.0}) {
    HandBuilt h(row_of(4));
    Runner r(h, AeParams{});
    r.step(1, {crack(1, 2, 3.0)});
    const double f = 5.0 * sign;  // N per metre of thickness; sign -1: closing
    h.set_force(1, 0, -f, 0);
    h.set_force(2, 3, f, 0);
    r.step(2);
    const auto events = r.all();
    REQUIRE(events.size() == 1);
    const auto& m = events[0].tensor;
    // m_xx = sum dF_x R_x = (-f)(-2R) + f (2R) = 4 R f: the contact points are 2R from the centre.
    CHECK(m[kMxx] == Approx(4 * kR * f).epsilon(1e-12));  // round-off only
    CHECK((m[kMxx] + m[kMyy] + m[kMzz]) * sign > 0);
  }
}

TEST_CASE("the moment tensor of a two-crack event is the sum of the force changes since each source joined", "[ae][tensor]") {
  // A hexagon of seven disks: centre 0 and ring 1..6, every neighbour touching.
  std::vector<std::array<double, 3>> x = {{0, 0, 0}};
  for (int k = 0; k < 6; ++k) x.push_back({2 * kR * std::cos(k * kPi / 3), 2 * kR * std::sin(k * kPi / 3), 0});
  HandBuilt h(x);
  auto first = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), h.cs.first);
  auto second = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), h.cs.second);
  REQUIRE(h.cs.count == 12);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  // force_on_second of every contact at steps 1, 2 and 3: growing, so that step 3 is the peak.
  std::vector<std::array<std::array<double, 2>, 12>> f(4);
  for (int s = 1; s <= 3; ++s)
    for (int c = 0; c < 12; ++c) f[s][c] = {std::pow(10.0, s - 1) * u(rng), std::pow(10.0, s - 1) * u(rng)};
  auto set_all = [&](int s) {
    auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), h.cs.force_on_second);
    for (int c = 0; c < 12; ++c) v(c, 0) = f[s][c][0], v(c, 1) = f[s][c][1];
    Kokkos::deep_copy(h.cs.force_on_second, v);
  };
  Runner r(h, AeParams{});
  set_all(1);
  r.step(1, {crack(0, 1, 1.0, 0.0)});  // sources 0 and 1, F0 at step 1
  set_all(2);
  r.step(2, {crack(2, 3, -0.5, 1.3, kShearCrack)});  // sources 2 and 3, F0 at step 2
  set_all(3);
  r.step(3);
  const auto events = r.all();
  REQUIRE(events.size() == 1);
  const auto& e = events[0];
  CHECK(e.tension_cracks == 1);
  CHECK(e.shear_cracks == 1);
  CHECK(e.peak_step == 3);

  const double centre[2] = {0.25e-3, 0.65e-3};
  double expected[kAeTensorSize] = {0, 0, 0, 0, 0, 0};
  auto add = [&](int source, int since) {
    for (int c = 0; c < 12; ++c) {
      if (first(c) != source && second(c) != source) continue;
      const double sign = first(c) == source ? 1.0 : -1.0;  // force the source exerts on the partner
      const int a = first(c), b = second(c);
      const double point[2] = {0.5 * (x[a][0] + x[b][0]) - centre[0], 0.5 * (x[a][1] + x[b][1]) - centre[1]};
      const double df[2] = {sign * (f[3][c][0] - f[since][c][0]), sign * (f[3][c][1] - f[since][c][1])};
      expected[kMxx] += df[0] * point[0];
      expected[kMyy] += df[1] * point[1];
      expected[kMxy] += 0.5 * (df[0] * point[1] + df[1] * point[0]);
    }
  };
  add(0, 1);
  add(1, 1);
  add(2, 2);
  add(3, 2);
  for (int q = 0; q < kAeTensorSize; ++q) {
    INFO("component " << q);
    // Round-off of sums of terms of size 10 N x 2 mm, in another order.
    CHECK(e.tensor[q] == Approx(expected[q]).margin(1e-13));
  }
  CHECK(e.m0 == Approx(scalar_moment_of(expected)).epsilon(1e-12));
}

TEST_CASE("R-values of the reference dipoles: +-42.86 for a tensile or compressive one, 0 for shear", "[ae][tensor]") {
  const double m = 3.7;
  // R = 100 m / (m + 2m/3 + m/3 + m/3) = 300 / 7 exactly.
  CHECK(r_value({m, 0, 0}) == Approx(300.0 / 7.0).epsilon(1e-14));
  CHECK(r_value({0, 0, -m}) == Approx(-300.0 / 7.0).epsilon(1e-14));
  CHECK(r_value({m, 0, -m}) == Approx(0.0).margin(1e-14));
  CHECK(r_value({m, m, m}) == Approx(100.0));
  CHECK(std::isnan(r_value({0, 0, 0})));
  AeClassification c;
  CHECK(classify_source(42.86, c) == kTensileSource);
  CHECK(classify_source(0.0, c) == kShearSource);
  CHECK(classify_source(-42.86, c) == kCompressiveSource);
  // Mw of 1 N m: (2/3) log10(1) - 6.
  CHECK(moment_magnitude(1.0) == Approx(-6.0));
  CHECK(moment_magnitude(1e9) == Approx(0.0).margin(1e-14));
}

namespace {

// Flat joints on a hand-placed set of disks with the given fixed velocities; AE on.
Simulation<2> bonded(const std::vector<std::array<double, 3>>& centres, const std::vector<double>& radii,
                     const std::vector<std::array<double, 2>>& velocities, const std::vector<int>& fixed_flags,
                     const FlatJointLaw& law) {
  const int n = static_cast<int>(centres.size());
  Particles<2> p(n);
  auto x = Kokkos::create_mirror_view(p.x);
  auto v = Kokkos::create_mirror_view(p.v);
  auto r = Kokkos::create_mirror_view(p.radius);
  auto fixed = Kokkos::create_mirror_view(p.fixed);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 2; ++k) {
      x(i, k) = centres[i][k];
      v(i, k) = velocities[i][k];
    }
    r(i) = radii[i];
    fixed(i) = fixed_flags[i];
  }
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.v, v);
  Kokkos::deep_copy(p.radius, r);
  Kokkos::deep_copy(p.fixed, fixed);
  assign_mass(p, 2500.0);
  SimulationConfig config;
  config.flat_joints = true;
  config.joint_law = law;
  config.range = 0.1 * kR;
  config.acoustic_emission = true;
  Simulation<2> sim(p, WallSet<2>{}, config);
  JointInstallation how;
  how.installation_gap = 0.1 * kR;
  sim.install_flat_joints(how);
  return sim;
}

// Sets the velocity of particle i (a fixed one keeps it).
void set_velocity(Simulation<2>& sim, int i, double vx, double vy) {
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), sim.particles().v);
  v(i, 0) = vx;
  v(i, 1) = vy;
  Kokkos::deep_copy(sim.particles().v, v);
}

// The end disks of a row move for `pulse` steps (a step of velocity), then stand; returns the
// cracks of the next `steps` steps.
std::vector<Crack> pulse_ends(Simulation<2>& sim, int n, const std::array<double, 2>& end_velocity, int pulse, int steps) {
  set_velocity(sim, 0, -end_velocity[0], -end_velocity[1]);
  set_velocity(sim, n - 1, end_velocity[0], end_velocity[1]);
  sim.run(pulse);
  set_velocity(sim, 0, 0, 0);
  set_velocity(sim, n - 1, 0, 0);
  sim.run(steps - pulse);
  return sim.drain_cracks();
}

// One pulse of a chain of n disks (mass m, joint stiffness k, per metre of thickness) carries
// about v sqrt(k m) (the chain impedance): the end speed for a pulse of `fraction` of `force`.
double pulse_speed(double fraction, double force, double k) {
  const double mass = 2500.0 * kPi * kR * kR;
  return fraction * force / std::sqrt(k * mass);
}

}  // namespace

TEST_CASE("a bonded chain broken in tension at its middle joint emits R = +42.86 along the chain", "[ae][physics]") {
  // Ten disks along x, the end ones moved outwards for six steps: two tension pulses of 0.6 of
  // the joint strength meet at the middle joint, which alone breaks (all its elements at once).
  constexpr int n = 10;
  std::vector<std::array<double, 3>> x;
  std::vector<int> fixed;
  for (int i = 0; i < n; ++i) {
    x.push_back({2 * kR * i, 0, 0});
    fixed.push_back(i == 0 || i == n - 1 ? kFixVelocity | kFixSpin : 0);
  }
  FlatJointLaw law;
  law.cohesion = 1e15;  // tension only
  const double area = 2 * law.radius_multiplier * kR, kn = law.modulus / (2 * kR);
  Simulation<2> sim = bonded(x, std::vector<double>(n, kR), std::vector<std::array<double, 2>>(n, {0, 0}), fixed, law);
  const double speed = pulse_speed(0.6, law.tensile_strength * area, kn * area);
  const auto cracks = pulse_ends(sim, n, {speed, 0}, 6, 400);
  REQUIRE(cracks.size() == 8);
  for (const auto& c : cracks) {
    CHECK(c.first == n / 2 - 1);
    CHECK(c.second == n / 2);
    CHECK(c.type == kTensionCrack);
  }
  const auto records = sim.drain_ae_events(true);
  REQUIRE(records.size() == 1);
  const AeEvent e = analyse_event(records[0], AeClassification{});
  CHECK(e.sources == 2);
  CHECK(e.tension_cracks == 8);
  CHECK(e.m0 > 0);
  // Every force lies on the x axis, so the tensor is diag(m, 0, 0) up to round-off of the
  // centre's y (the element centroids' +-y offsets cancel to ~1e-19 m): R = 300/7 to 1e-9.
  CHECK(e.r_value == Approx(300.0 / 7.0).epsilon(1e-9));
  CHECK(e.source_type == kTensileSource);
  CHECK(e.eigenvalues[0] > 0);  // opening: positive trace
  const auto axis = principal_axis(e);
  CHECK(std::fabs(axis[0]) == Approx(1.0).epsilon(1e-12));
}

TEST_CASE("a bonded column whose middle joint slips in shear under compression emits |R| well below 30", "[ae][physics]") {
  // Ten disks along y, compressed to 0.5 c A through the end disks, then sheared by moving the
  // end disks along x for six steps: two shear pulses of 0.6 c A meet at the middle joint. The
  // disks' spins are held, so that the joints carry shear without bending (free, a column one
  // disk wide is a beam and its bending moment dominates). Friction angle 0: the shear strength
  // is c whatever the compression; no tension failure.
  constexpr int n = 10;
  std::vector<std::array<double, 3>> x;
  std::vector<int> fixed;
  for (int i = 0; i < n; ++i) {
    x.push_back({0, 2 * kR * i, 0});
    fixed.push_back(i == 0 || i == n - 1 ? kFixVelocity | kFixSpin : kFixSpin);
  }
  FlatJointLaw law;
  law.tensile_strength = 1e15;
  law.tan_friction_angle = 0.0;
  const double area = 2 * law.radius_multiplier * kR, kn = law.modulus / (2 * kR);
  Simulation<2> sim = bonded(x, std::vector<double>(n, kR), std::vector<std::array<double, 2>>(n, {0, 0}), fixed, law);
  // Compression: the ends approach by N / (kn A / (n - 1)) over 400 steps, then hold 400.
  const double normal_force = 0.5 * law.cohesion * area;
  const double approach = normal_force / (kn * area / (n - 1));
  const auto squeezed = pulse_ends(sim, n, {0, -0.5 * approach / (400 * sim.dt())}, 400, 800);
  REQUIRE(squeezed.empty());
  const double speed = pulse_speed(0.6, law.cohesion * area, kn / law.stiffness_ratio * area);
  const auto cracks = pulse_ends(sim, n, {speed, 0}, 6, 400);
  REQUIRE(cracks.size() == 8);
  for (const auto& c : cracks) {
    CHECK(c.first == n / 2 - 1);
    CHECK(c.second == n / 2);
    CHECK(c.type == kShearCrack);
  }
  const auto records = sim.drain_ae_events(true);
  REQUIRE(records.size() == 1);
  const AeEvent e = analyse_event(records[0], AeClassification{});
  CHECK(e.shear_cracks == 8);
  // A slip with the normal force kept: a double couple m_xy, whose principal axes lie at 45
  // degrees; the normal-force oscillations of the compressed column leave |R| of about 1.
  CHECK(std::fabs(e.r_value) < 5.0);
  CHECK(e.source_type == kShearSource);
  CHECK(std::fabs(e.tensor[kMxy]) > 10 * std::fabs(e.tensor[kMxx] + e.tensor[kMyy]));
  const auto axis = principal_axis(e);
  CHECK(std::fabs(axis[0]) == Approx(std::sqrt(0.5)).epsilon(0.05));
}
