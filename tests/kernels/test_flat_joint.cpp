// Single flat joints against their analytic answers (spec: flat-joint.md, What must be tested).
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include "kernels/flat_joint.hpp"
#include "tests/spaces.hpp"

using namespace fjdem;

namespace {

constexpr int kMaxElements = 32;
constexpr int kMaxCracks = 64;

// What one joint's elements hold, as the host sees it after each step.
struct HostElements {
  struct Record {
    int element, type;
  };
  int state_[kMaxElements];
  double gap_[kMaxElements], normal_[kMaxElements], shear_[kMaxElements][2];
  std::vector<Record> cracks;
  HostElements(int initial_state, double initial_gap) {
    for (int e = 0; e < kMaxElements; ++e) {
      state_[e] = initial_state;
      gap_[e] = initial_gap;
      normal_[e] = shear_[e][0] = shear_[e][1] = 0.0;
    }
  }
  double gap(int e) const { return gap_[e]; }
  double normal(int e) const { return normal_[e]; }
  double shear(int e, int k) const { return shear_[e][k]; }
};

// The same arrays in the memory of the space the joint law runs on, as flat_joint_step wants them.
template <int Dim, class Memory>
struct SpaceElements {
  Kokkos::View<int[kMaxElements], Memory> states{"state"};
  Kokkos::View<double[kMaxElements], Memory> gaps{"gap"}, normals{"normal"};
  Kokkos::View<double[kMaxElements][2], Memory> shears{"shear"};
  Kokkos::View<int, Memory> crack_count{"crack_count"};
  Kokkos::View<int[kMaxCracks][2], Memory> crack_records{"cracks"};  // element, type
  KOKKOS_INLINE_FUNCTION int& state(int e) const { return states(e); }
  KOKKOS_INLINE_FUNCTION double& gap(int e) const { return gaps(e); }
  KOKKOS_INLINE_FUNCTION double& normal(int e) const { return normals(e); }
  KOKKOS_INLINE_FUNCTION double& shear(int e, int k) const { return shears(e, k); }
  KOKKOS_INLINE_FUNCTION void on_crack(int e, int type, const Vec<Dim>&) const {
    const int slot = Kokkos::atomic_fetch_add(&crack_count(), 1);
    if (slot >= kMaxCracks) return;  // the host sees count > capacity
    crack_records(slot, 0) = e;
    crack_records(slot, 1) = type;
  }

  void push(const HostElements& host) const {
    auto s = Kokkos::create_mirror_view(states);
    auto g = Kokkos::create_mirror_view(gaps);
    for (int e = 0; e < kMaxElements; ++e) {
      s(e) = host.state_[e];
      g(e) = host.gap_[e];
    }
    Kokkos::deep_copy(states, s);
    Kokkos::deep_copy(gaps, g);
  }
  void pull(HostElements& host) const {
    auto s = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), states);
    auto g = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), gaps);
    auto n = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), normals);
    auto f = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), shears);
    for (int e = 0; e < kMaxElements; ++e) {
      host.state_[e] = s(e);
      host.gap_[e] = g(e);
      host.normal_[e] = n(e);
      host.shear_[e][0] = f(e, 0);
      host.shear_[e][1] = f(e, 1);
    }
    int count = 0;
    Kokkos::deep_copy(count, crack_count);
    REQUIRE(count <= kMaxCracks);
    auto c = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), crack_records);
    for (int k = static_cast<int>(host.cracks.size()); k < count; ++k) host.cracks.push_back({c(k, 0), c(k, 1)});
  }
};

// What one evaluation of the law returns to the host.
template <int Dim>
struct LawResult {
  JointStep<Dim> step;
  Vec<Dim> t1;
};

// Two particles of radius R, a at the origin, b on +x, moved by prescribed velocities. The joint
// law runs on Space; `elem` is the host's copy of the element arrays after each evaluation.
template <int Dim, class Space>
struct Pair {
  FlatJointLaw law;
  double r = 1e-3, dt = 1e-7;
  Vec<Dim> xa = Vec<Dim>::zero(), xb = Vec<Dim>::zero(), va = Vec<Dim>::zero(), vb = Vec<Dim>::zero();
  Spin<Dim> wa = Spin<Dim>::zero(), wb = Spin<Dim>::zero();
  Vec<Dim> t1 = Vec<Dim>::zero();
  HostElements elem;
  SpaceElements<Dim, typename Space::memory_space> on_space;
  JointStep<Dim> last;

  Pair(int state, double gap) : elem(state, gap) {
    law.tan_friction_angle = std::tan(20.0 * kPi / 180.0);
    xb[0] = 2 * r;
    on_space.push(elem);
  }
  int elements() const { return law.element_count(Dim); }
  double rbar() const { return law.radius_multiplier * r; }
  double kn() const { return law.modulus / (2 * r); }
  double ks() const { return kn() / law.stiffness_ratio; }
  double area() const { return interface_area<Dim>(rbar()); }

  // The law at the current positions and velocities, on Space.
  void evaluate() {
    REQUIRE(elements() <= kMaxElements);
    const FlatJointLaw fj = law;
    const double radius = r, step_dt = dt;
    const Vec<Dim> pa = xa, pb = xb, ua = va, ub = vb, t = t1;
    const Spin<Dim> sa = wa, sb = wb;
    const auto elements_on_space = on_space;
    const LawResult<Dim> result = testing::run_on<Space>(KOKKOS_LAMBDA() {
      LawResult<Dim> out;
      out.t1 = t;
      const auto g = pair_geometry<Dim>(pa, ua, sa, radius, pb, ub, sb, radius);
      out.step = flat_joint_step<Dim>(fj, pa, sa, radius, pb, sb, radius, g, step_dt, out.t1, elements_on_space);
      return out;
    });
    last = result.step;
    t1 = result.t1;
    on_space.pull(elem);
  }
  // One step with the current velocities, then positions advance.
  void step() {
    evaluate();
    xa += dt * va;
    xb += dt * vb;
  }
  // Moves b relative to a by `displacement` (and rotates b by `rotation`) over `steps` steps.
  void move(const Vec<Dim>& displacement, const Spin<Dim>& rotation, int steps) {
    vb = (1.0 / (steps * dt)) * displacement;
    wb = (1.0 / (steps * dt)) * rotation;
    for (int s = 0; s < steps; ++s) step();
    vb = Vec<Dim>::zero();
    wb = Spin<Dim>::zero();
  }
  // Slides b around a by `distance` (arc length) with the centre distance held: pure shear of
  // the joint, whose frame turns with the line of centres.
  void slide(double distance, int steps) {
    const double d0 = norm(xb - xa);
    for (int s = 0; s < steps; ++s) {
      const Vec<Dim> n = (1.0 / norm(xb - xa)) * (xb - xa);
      Vec<Dim> t = Vec<Dim>::zero();
      t[0] = -n[1];
      t[1] = n[0];
      vb = (distance / (steps * dt)) * t;
      step();
      xb = xa + (d0 / norm(xb - xa)) * (xb - xa);
    }
    vb = Vec<Dim>::zero();
  }
  // Bends the joint by `angle` about z, turning a and b oppositely so the contact does not slide.
  void bend(double angle, int steps) {
    Spin<Dim> w = Spin<Dim>::zero();
    w[Dim == 2 ? 0 : 2] = 0.5 * angle / (steps * dt);
    wb = w;
    wa = -w;
    for (int s = 0; s < steps; ++s) step();
    wa = wb = Spin<Dim>::zero();
  }
  double total_normal() const {
    double s = 0;
    for (int e = 0; e < elements(); ++e) s += elem.normal(e);
    return s;
  }
  // Sum of Ae (re . axis)^2 over elements: the bending second moment of the discrete interface.
  double second_moment(int axis) const {
    double s = 0;
    for (int e = 0; e < elements(); ++e) {
      double a, off[2];
      element_geometry<Dim>(law, e, rbar(), a, off);
      s += a * off[axis] * off[axis];
    }
    return s;
  }
};

template <int Dim>
Vec<Dim> along(int k, double value) {
  Vec<Dim> v = Vec<Dim>::zero();
  v[k] = value;
  return v;
}

template <int Dim, class Space>
void normal_and_shear_stiffness() {
  Pair<Dim, Space> pair(kBonded, 0.0);
  const double d = 1e-8;  // far below the strength
  pair.move(along<Dim>(0, d), Spin<Dim>::zero(), 10);
  // Tension: Fn = kn A d, and the force on b pulls it back (-x).
  CHECK(pair.total_normal() == Approx(pair.kn() * pair.area() * d).epsilon(1e-9));
  CHECK(pair.last.force_on_b[0] == Approx(-pair.kn() * pair.area() * d).epsilon(1e-9));
  pair.move(along<Dim>(1, d), Spin<Dim>::zero(), 10);
  // Shear resists the tangential displacement with ks A. The displacement also turns the line of
  // centres by d / (2R) = 5e-6 rad, which the tolerance covers.
  CHECK(pair.last.force_on_b[1] == Approx(-pair.ks() * pair.area() * d).epsilon(1e-5));
}

template <int Dim, class Space>
void bending_stiffness() {
  Pair<Dim, Space> pair(kBonded, 0.0);
  const double theta = 1e-6;
  pair.bend(theta, 10);  // about z: bends the joint in the x-y plane
  // M = kn sum Ae re^2 theta, resisting the bend; the joint frame's t1 lies along y (2D:
  // t = z x n; 3D: the first normal direction chosen), so the lever is offset[0].
  const double expected = pair.kn() * pair.second_moment(0) * theta;
  CHECK(norm(pair.last.force_on_b) < 1e-9 * pair.kn() * pair.area() * pair.r * theta);
  CHECK(pair.last.moment_on_b[Dim == 2 ? 0 : 2] == Approx(-expected).epsilon(1e-9));
  CHECK(pair.last.moment_on_a[Dim == 2 ? 0 : 2] == Approx(expected).epsilon(1e-9));
}

// The element layout tiles the interface: areas add up to A, and the second moment approaches
// the continuum one, 2 Rbar^3 / 3 (segment) and pi Rbar^4 / 4 (disk), as elements are refined.
template <int Dim>
void element_layout_tiles_the_interface(int n_fine, int rings, int sectors) {
  FlatJointLaw law;
  law.elements = n_fine;
  law.rings = rings;
  law.sectors = sectors;
  const double rbar = 1.0;
  double area_sum = 0, moment = 0;
  for (int e = 0; e < law.element_count(Dim); ++e) {
    double a, off[2];
    element_geometry<Dim>(law, e, rbar, a, off);
    area_sum += a;
    moment += a * off[0] * off[0];
  }
  CHECK(area_sum == Approx(interface_area<Dim>(rbar)).epsilon(1e-12));
  const double continuum = Dim == 2 ? 2.0 / 3.0 : kPi / 4.0;
  // Centroid lumping underestimates by O(1/elements^2): below 0.5 % for these layouts.
  CHECK(moment == Approx(continuum).epsilon(0.005));
}

// Twist (3D): bend-only by default (no resistance), ks sum Ae |re|^2 when twist is on.
template <class Space>
void twisting_stiffness(bool twist) {
  Pair<3, Space> pair(kBonded, 0.0);
  pair.law.twist = twist;
  const double theta = 1e-6;
  pair.move(Vec<3>::zero(), Spin<3>{{theta, 0, 0}}, 10);  // about the normal x
  const double polar = pair.second_moment(0) + pair.second_moment(1);
  const double expected = twist ? -pair.ks() * polar * theta : 0.0;
  CHECK(pair.last.moment_on_b[0] == Approx(expected).margin(1e-12 * pair.ks() * polar * theta + 1e-30).epsilon(1e-6));
}

// Pure pull: every element breaks in tension at once, when its force reaches sigma_t Ae.
template <int Dim, class Space>
void tension_failure() {
  Pair<Dim, Space> pair(kBonded, 0.0);
  const double at_strength = pair.law.tensile_strength / pair.kn();  // opening at sigma = sigma_t
  pair.move(along<Dim>(0, 0.999 * at_strength), Spin<Dim>::zero(), 100);
  REQUIRE(pair.elem.cracks.empty());
  CHECK(pair.total_normal() == Approx(0.999 * pair.law.tensile_strength * pair.area()).epsilon(1e-9));
  pair.move(along<Dim>(0, 0.002 * at_strength), Spin<Dim>::zero(), 2);
  REQUIRE(static_cast<int>(pair.elem.cracks.size()) == pair.elements());
  for (const auto& c : pair.elem.cracks) CHECK(c.type == kTensionCrack);
  // Broken and open: no force, and the joint reports full separation once the surfaces part.
  CHECK(pair.total_normal() == 0.0);
  CHECK(norm(pair.last.force_on_b) == 0.0);
}

// Under a normal pre-stress sigma (compression), shear failure at (c + |sigma| tan phi_b) Ae;
// afterwards the elements slide at mu |Fn|.
template <int Dim, class Space>
void shear_failure_then_friction() {
  Pair<Dim, Space> pair(kBonded, 0.0);
  const double sigma = 5e6;  // compression, Pa
  pair.move(along<Dim>(0, -sigma / pair.kn()), Spin<Dim>::zero(), 10);
  const double strength = pair.law.cohesion + sigma * pair.law.tan_friction_angle;
  const double slip_at_strength = strength / pair.ks();
  // Shear in small steps and record the largest shear force before failure.
  const int steps = 2000;
  const double step = 1.2 * slip_at_strength / steps;
  double peak = 0;
  for (int s = 0; s < steps && pair.elem.cracks.empty(); ++s) {
    pair.slide(step, 1);
    if (pair.elem.cracks.empty()) {
      double shear = 0;
      for (int e = 0; e < pair.elements(); ++e) shear += std::hypot(pair.elem.shear(e, 0), Dim == 3 ? pair.elem.shear(e, 1) : 0.0);
      peak = std::max(peak, shear);
    }
  }
  REQUIRE(static_cast<int>(pair.elem.cracks.size()) == pair.elements());
  for (const auto& c : pair.elem.cracks) CHECK(c.type == kShearCrack);
  // Failure within one shear increment (ks A step = 1/1700 of the strength) of the analytic value.
  CHECK(peak <= strength * pair.area());
  CHECK(peak == Approx(strength * pair.area()).epsilon(1.0 / 1500));
  // Keep sliding: the shear force is the Coulomb limit of the normal force.
  pair.slide(10 * step, 10);
  const double normal = std::fabs(pair.total_normal());
  CHECK(normal == Approx(sigma * pair.area()).epsilon(1e-9));
  double shear = 0;
  for (int e = 0; e < pair.elements(); ++e)
    shear += std::hypot(pair.elem.shear(e, 0), Dim == 3 ? pair.elem.shear(e, 1) : 0.0);
  CHECK(shear == Approx(pair.law.friction * normal).epsilon(1e-9));
}

// Bending cracks the outermost elements first (they carry the largest opening).
template <int Dim, class Space>
void progressive_bending_failure() {
  Pair<Dim, Space> pair(kBonded, 0.0);
  int first_element = -1;
  for (int s = 0; s < 10000 && pair.elem.cracks.empty(); ++s) pair.bend(1e-5, 1);
  REQUIRE_FALSE(pair.elem.cracks.empty());
  first_element = pair.elem.cracks.front().element;
  CHECK(pair.elem.cracks.front().type == kTensionCrack);
  // The element with the largest |offset| along t1 (2D: 0 or N-1; 3D: an outer-ring element).
  double largest = 0, first_offset = 0;
  for (int e = 0; e < pair.elements(); ++e) {
    double a, off[2];
    element_geometry<Dim>(pair.law, e, pair.rbar(), a, off);
    largest = std::max(largest, std::fabs(off[0]));
    if (e == first_element) first_offset = std::fabs(off[0]);
  }
  CHECK(first_offset == Approx(largest));
  // Keep bending: the failure spreads inwards.
  const size_t before = pair.elem.cracks.size();
  for (int s = 0; s < 20000 && pair.elem.cracks.size() == before; ++s) pair.bend(1e-5, 1);
  REQUIRE(pair.elem.cracks.size() > before);
  // The next elements to break lie further in.
  double a, off[2];
  element_geometry<Dim>(pair.law, pair.elem.cracks[before].element, pair.rbar(), a, off);
  CHECK(std::fabs(off[0]) < largest);
}

// A gapped (unbonded) joint carries nothing until its gap g0 closes, then kn A (d - g0).
template <int Dim, class Space>
void gapped_joint_closes() {
  const double g0 = 2e-6;
  Pair<Dim, Space> pair(kUnbonded, g0);
  pair.move(along<Dim>(0, -0.9 * g0), Spin<Dim>::zero(), 10);
  CHECK(pair.total_normal() == 0.0);
  CHECK(norm(pair.last.force_on_b) == 0.0);
  pair.move(along<Dim>(0, -0.6 * g0), Spin<Dim>::zero(), 10);
  CHECK(pair.total_normal() == Approx(-pair.kn() * pair.area() * 0.5 * g0).epsilon(1e-6));
  // An unbonded element never carries tension.
  pair.move(along<Dim>(0, 3.0 * g0), Spin<Dim>::zero(), 10);
  CHECK(pair.total_normal() == 0.0);
}

// A loaded joint turned rigidly (both particles with the same spin, centres on the circle)
// keeps every element force; the force vector turns with the pair.
template <int Dim, class Space>
void rigid_rotation_invariance() {
  Pair<Dim, Space> pair(kBonded, 0.0);
  pair.move(along<Dim>(0, -1e-8) + along<Dim>(1, 5e-9), Spin<Dim>::zero(), 10);
  pair.bend(2e-7, 10);
  const HostElements loaded = pair.elem;
  const Vec<Dim> force_before = pair.last.force_on_b;
  // Rotate by 90 degrees about z through a's centre in 2000 exact steps (positions from the
  // exact rotation; velocities are the rigid-body field).
  const int steps = 2000;
  const double omega = 0.5 * kPi / (steps * pair.dt);
  const Vec<Dim> xb0 = pair.xb;
  for (int s = 1; s <= steps; ++s) {
    Spin<Dim> w = Spin<Dim>::zero();
    w[Dim == 2 ? 0 : 2] = omega;
    pair.wa = pair.wb = w;
    pair.va = Vec<Dim>::zero();
    pair.vb = cross(w, pair.xb - pair.xa);
    pair.evaluate();
    const double angle = omega * pair.dt * s;
    Vec<Dim> xb = Vec<Dim>::zero();
    xb[0] = std::cos(angle) * xb0[0] - std::sin(angle) * xb0[1];
    xb[1] = std::sin(angle) * xb0[0] + std::cos(angle) * xb0[1];
    pair.xb = xb;
  }
  // The forces at the final, turned position (no further motion).
  pair.wa = pair.wb = Spin<Dim>::zero();
  pair.vb = Vec<Dim>::zero();
  pair.step();
  // Element forces: unchanged to round-off (the rigid-body field gives zero relative motion).
  for (int e = 0; e < pair.elements(); ++e) {
    CHECK(pair.elem.normal(e) == Approx(loaded.normal(e)).epsilon(1e-9));
    CHECK(pair.elem.shear(e, 0) == Approx(loaded.shear(e, 0)).epsilon(1e-9));
    CHECK(pair.elem.gap(e) == Approx(loaded.gap(e)).epsilon(1e-9));
  }
  // The global force turned by 90 degrees: (fx, fy) -> (-fy, fx).
  CHECK(pair.last.force_on_b[0] == Approx(-force_before[1]).epsilon(1e-9));
  CHECK(pair.last.force_on_b[1] == Approx(force_before[0]).epsilon(1e-9));
}

}  // namespace

// The single-joint tests run the law on every execution space of the build (tests/spaces.hpp).
TEMPLATE_LIST_TEST_CASE("a 2D flat joint has normal stiffness kn A and shear stiffness ks A", "[flat-joint][2d]",
                        testing::EnabledSpaces) {
  normal_and_shear_stiffness<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("a 3D flat joint has normal stiffness kn A and shear stiffness ks A", "[flat-joint][3d]",
                        testing::EnabledSpaces) {
  normal_and_shear_stiffness<3, TestType>();
}
TEMPLATE_LIST_TEST_CASE("a 2D flat joint resists bending with kn sum Ae re^2", "[flat-joint][2d]", testing::EnabledSpaces) {
  bending_stiffness<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("a 3D flat joint resists bending with kn sum Ae re^2", "[flat-joint][3d]", testing::EnabledSpaces) {
  bending_stiffness<3, TestType>();
}
TEST_CASE("flat-joint elements tile the segment and the disk", "[flat-joint]") {
  element_layout_tiles_the_interface<2>(64, 1, 1);
  element_layout_tiles_the_interface<3>(1, 16, 64);
}

TEMPLATE_LIST_TEST_CASE("a 3D flat joint does not resist twist by default (PFC bend-only)", "[flat-joint][3d]", testing::EnabledSpaces) {
  twisting_stiffness<TestType>(false);
}
TEMPLATE_LIST_TEST_CASE("a 3D flat joint with twist on resists it with ks sum Ae |re|^2", "[flat-joint][3d]", testing::EnabledSpaces) {
  twisting_stiffness<TestType>(true);
}
TEMPLATE_LIST_TEST_CASE("2D: every element breaks in tension at exactly sigma_t Ae under pure pull", "[flat-joint][2d]", testing::EnabledSpaces) {
  tension_failure<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("3D: every element breaks in tension at exactly sigma_t Ae under pure pull", "[flat-joint][3d]", testing::EnabledSpaces) {
  tension_failure<3, TestType>();
}
TEMPLATE_LIST_TEST_CASE("2D: shear failure at (c - sigma tan phi_b) Ae under pre-stress, then sliding at mu Fn", "[flat-joint][2d]",
                        testing::EnabledSpaces) {
  shear_failure_then_friction<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("3D: shear failure at (c - sigma tan phi_b) Ae under pre-stress, then sliding at mu Fn", "[flat-joint][3d]",
                        testing::EnabledSpaces) {
  shear_failure_then_friction<3, TestType>();
}
TEMPLATE_LIST_TEST_CASE("2D: bending breaks the outermost element first", "[flat-joint][2d]", testing::EnabledSpaces) {
  progressive_bending_failure<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("3D: bending breaks an outer-ring element first", "[flat-joint][3d]", testing::EnabledSpaces) {
  progressive_bending_failure<3, TestType>();
}
TEMPLATE_LIST_TEST_CASE("2D: a gapped joint carries nothing until its gap closes", "[flat-joint][2d]", testing::EnabledSpaces) {
  gapped_joint_closes<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("3D: a gapped joint carries nothing until its gap closes", "[flat-joint][3d]", testing::EnabledSpaces) {
  gapped_joint_closes<3, TestType>();
}
TEMPLATE_LIST_TEST_CASE("2D: a rigid rotation of a loaded joint leaves every element force unchanged", "[flat-joint][2d]",
                        testing::EnabledSpaces) {
  rigid_rotation_invariance<2, TestType>();
}
TEMPLATE_LIST_TEST_CASE("3D: a rigid rotation of a loaded joint leaves every element force unchanged", "[flat-joint][3d]",
                        testing::EnabledSpaces) {
  rigid_rotation_invariance<3, TestType>();
}
