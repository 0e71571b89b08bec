// Fabric and contact-force anisotropy (spec: fabric.md) against sampling theory and analytic sets.
//
// Sampling errors used below, for N independent unit normals (docs/fabric.md derives them):
// - 3D isotropic: a = (15/2)(F_zz - 1/3) has mean 0 and standard error 7.5 sqrt(Var(n_z^2) / N)
//   = sqrt(5 / N) (E n_z^4 = 1/5). F22 - F33 across the axis is the length of a 2D Gaussian vector
//   (F_xx - F_yy, 2 F_xy) of variance 4 / (15 N) per component: a Rayleigh variable, so
//   b = 1.25 (F22 - F33) stays below 1.25 x 3.44 sqrt(4 / (15 N)) with probability 99.73 % (3 sigma):
//   P(R > r) = exp(-r^2 / 2 s^2), r = s sqrt(2 ln(1 / 0.0027)) = 3.44 s.
// - 2D isotropic: F1 - F2 is Rayleigh with s^2 = 1 / (2 N) per component, a = 2 (F1 - F2).
// - Drawn from a known density: the standard error of a is 7.5 sd(n_axis^2) / sqrt(N) (3D) and
//   2 sd(cos 2(theta - theta_a)) / sqrt(N) (2D), of b 1.25 sd(n_x^2 - n_y^2) / sqrt(N), taken from
//   the sample itself.
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <filesystem>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "analysis/fabric.hpp"
#include "lab/laboratory.hpp"
#include "kernels/fabric.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

constexpr double kRayleigh3Sigma = 3.44;  // sqrt(2 ln(1 / 0.0027))

FabricSums unit_force_sums(const std::vector<std::array<double, 3>>& normals, int dimension) {
  FabricSums s;
  const double no_shear[3] = {0.0, 0.0, 0.0};
  for (const auto& n : normals) add_contact(s, dimension, n.data(), 1.0, no_shear);
  return s;
}

double standard_deviation(const std::vector<double>& v) {
  double mean = 0.0, square = 0.0;
  for (double x : v) mean += x;
  mean /= v.size();
  for (double x : v) square += (x - mean) * (x - mean);
  return std::sqrt(square / (v.size() - 1));
}

// Contacts built by hand on the device: particle positions, pairs, the force on the second
// particle, touching flags and joints (-1 none, 0 unbonded joint, 1 joint with a bonded element).
template <int Dim>
struct HandContacts {
  Particles<Dim> particles;
  ContactStore<Dim> contacts;
  FlatJointStore<Dim> joints;
};

template <int Dim>
HandContacts<Dim> hand_contacts(const std::vector<std::array<double, 3>>& x, const std::vector<std::array<int, 2>>& pairs,
                                const std::vector<std::array<double, 3>>& force, const std::vector<int>& touching,
                                const std::vector<int>& joint) {
  constexpr int kElements = 4;
  HandContacts<Dim> h;
  h.particles = testing::make_particles<Dim>(x, std::vector<std::array<double, 3>>(x.size(), {0, 0, 0}), 1e-4);
  const int m = static_cast<int>(pairs.size());
  auto& s = h.contacts;
  s.count = s.capacity = m;
  s.first = Kokkos::View<int*>("first", m);
  s.second = Kokkos::View<int*>("second", m);
  s.touching = Kokkos::View<int*>("touching", m);
  s.force_on_second = typename ContactStore<Dim>::Vectors("force_on_second", m);
  h.joints = allocate_flat_joints<Dim>(m, kElements);
  auto first = Kokkos::create_mirror_view(s.first);
  auto second = Kokkos::create_mirror_view(s.second);
  auto touch = Kokkos::create_mirror_view(s.touching);
  auto f = Kokkos::create_mirror_view(s.force_on_second);
  auto is_joint = Kokkos::create_mirror_view(h.joints.is_joint);
  auto state = Kokkos::create_mirror_view(h.joints.state);
  for (int c = 0; c < m; ++c) {
    first(c) = pairs[c][0];
    second(c) = pairs[c][1];
    touch(c) = touching[c];
    for (int k = 0; k < Dim; ++k) f(c, k) = force[c][k];
    is_joint(c) = joint[c] >= 0;
    for (int e = 0; e < kElements; ++e) state(c, e) = kUnbonded;
    if (joint[c] == 1) state(c, c % kElements) = kBonded;  // one intact element makes a bonded contact
  }
  Kokkos::deep_copy(s.first, first);
  Kokkos::deep_copy(s.second, second);
  Kokkos::deep_copy(s.touching, touch);
  Kokkos::deep_copy(s.force_on_second, f);
  Kokkos::deep_copy(h.joints.is_joint, is_joint);
  Kokkos::deep_copy(h.joints.state, state);
  return h;
}

// A ring of 72 contacts around particle 0 at angles (k + 1/2) 5 degrees, with normal force
// 1 + 0.5 cos 2 theta and shear force -0.2 sin 2 theta along t = (-sin, cos): the densities
// E = 1 / 2 pi, fn = 1 + a_n cos 2 theta (a_n = 0.5), ft = -a_t sin 2 theta (a_t = 0.2).
HandContacts<2> ring_2d() {
  const int m = 72;
  std::vector<std::array<double, 3>> x = {{0, 0, 0}};
  std::vector<std::array<int, 2>> pairs;
  std::vector<std::array<double, 3>> force;
  for (int k = 0; k < m; ++k) {
    const double theta = (k + 0.5) * 2.0 * kPi / m;
    const double n[2] = {std::cos(theta), std::sin(theta)};
    x.push_back({2e-4 * n[0], 2e-4 * n[1], 0});
    pairs.push_back({0, k + 1});
    const double fn = 1.0 + 0.5 * std::cos(2 * theta), ft = -0.2 * std::sin(2 * theta);
    force.push_back({fn * n[0] - ft * n[1], fn * n[1] + ft * n[0], 0});
  }
  return hand_contacts<2>(x, pairs, force, std::vector<int>(m, 1), std::vector<int>(m, -1));
}

}  // namespace

TEST_CASE("isotropic 3D contact normals give a and b within 3 sigma of zero", "[fabric]") {
  const int n = 20000;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const auto m = fabric_measures(unit_force_sums(draw_normals_3d(0.0, 0.0, n, seed), 3), 3, 2);
    INFO("seed " << seed << ": a = " << m.a << ", b = " << m.b);
    CHECK(std::fabs(m.a) < 3.0 * std::sqrt(5.0 / n));
    CHECK(m.b >= 0.0);
    CHECK(m.b < 1.25 * kRayleigh3Sigma * std::sqrt(4.0 / (15.0 * n)));
    CHECK(m.eigenvalues[0] + m.eigenvalues[1] + m.eigenvalues[2] == Approx(1.0).margin(1e-12));  // trace 1, round-off
  }
}

TEST_CASE("isotropic 2D contact normals give a within 3 sigma of zero", "[fabric]") {
  const int n = 20000;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const auto m = fabric_measures(unit_force_sums(draw_normals_2d(0.0, 0.0, n, seed), 2), 2, 1);
    INFO("seed " << seed << ": a = " << m.a);
    CHECK(m.a >= 0.0);
    CHECK(m.a < 2.0 * kRayleigh3Sigma * std::sqrt(1.0 / (2.0 * n)));
  }
}

TEST_CASE("normals drawn from a known 3D density recover its a and b within sampling error", "[fabric]") {
  const int n = 40000;
  struct Case {
    double a, b;
    int axis;
  };
  for (const Case k : {Case{0.4, 0.1, 2}, Case{-0.3, 0.05, 2}, Case{0.6, 0.0, 0}}) {
    const auto normals = draw_normals_3d(k.a, k.b, n, 11, k.axis);
    const auto m = fabric_measures(unit_force_sums(normals, 3), 3, k.axis);
    const int p = (k.axis + 1) % 3, q = (k.axis + 2) % 3;
    std::vector<double> along, across;
    for (const auto& v : normals) {
      along.push_back(v[k.axis] * v[k.axis]);
      across.push_back(v[p] * v[p] - v[q] * v[q]);
    }
    const double se_a = 7.5 * standard_deviation(along) / std::sqrt(n);
    const double se_b = 1.25 * standard_deviation(across) / std::sqrt(n);
    INFO("a = " << m.a << " (" << k.a << " +- " << se_a << "), b = " << m.b << " (" << k.b << " +- " << se_b << ")");
    CHECK(std::fabs(m.a - k.a) < 3.0 * se_a);
    // b is a magnitude (>= 0): for b = 0 it is Rayleigh, as in the isotropic case.
    if (k.b > 0.0) {
      CHECK(std::fabs(m.b - k.b) < 3.0 * se_b);
    } else {
      CHECK(m.b < kRayleigh3Sigma * se_b);
    }
    // The spec's F = diag(5 + 2a, 5 - a + 6b, 5 - a - 6b) / 15: the axial eigenvalue.
    CHECK(m.eigenvalues[k.a > 0 ? 0 : 2] == Approx((5 + 2 * k.a) / 15).margin(3.0 * se_a / 7.5));
  }
}

TEST_CASE("normals drawn from a known 2D density recover a and its direction within sampling error", "[fabric]") {
  const int n = 40000;
  const double a = 0.3, theta_a = 0.5;
  const auto normals = draw_normals_2d(a, theta_a, n, 5);
  const auto m = fabric_measures(unit_force_sums(normals, 2), 2, 1);
  std::vector<double> cos2, sin2;
  for (const auto& v : normals) {
    const double t = std::atan2(v[1], v[0]);
    cos2.push_back(std::cos(2 * (t - theta_a)));
    sin2.push_back(std::sin(2 * (t - theta_a)));
  }
  const double se_a = 2.0 * standard_deviation(cos2) / std::sqrt(n);
  // The direction: the noise across (cos, sin)(2 theta_a) over the vector's length a / 2.
  const double se_theta = standard_deviation(sin2) / (a * std::sqrt(n));
  INFO("a = " << m.a << " +- " << se_a << ", theta_a = " << m.theta_a << " +- " << se_theta);
  CHECK(std::fabs(m.a - a) < 3.0 * se_a);
  CHECK(std::fabs(m.theta_a - theta_a) < 3.0 * se_theta);
}

TEST_CASE("a 2D ring of contacts has F = I/2 and the analytic force tensor and rose", "[fabric]") {
  auto ring = ring_2d();
  ContactFabric<2> fabric(36, 1);
  const auto sums = fabric.sums(ring.particles, ring.contacts, ring.joints);
  const FabricSums& all = sums[kAllContacts];
  REQUIRE(all.count == 72);
  CHECK(sums[kBondedContacts].count == 0);
  // sum cos^2 over 72 equally spaced angles is exactly 36; the rest is round-off.
  CHECK(all.normal_normal[0][0] / 72 == Approx(0.5).margin(1e-14));
  CHECK(all.normal_normal[1][1] / 72 == Approx(0.5).margin(1e-14));
  CHECK(all.normal_normal[0][1] / 72 == Approx(0.0).margin(1e-14));
  // H = sum fn n n / sum fn = I/2 + (a_n / 4) diag(1, -1); mean fn = 1.
  CHECK(all.normal_force / 72 == Approx(1.0).margin(1e-14));
  CHECK(all.force_normal[0][0] / all.normal_force == Approx(0.625).margin(1e-14));
  CHECK(all.force_normal[1][1] / all.normal_force == Approx(0.375).margin(1e-14));
  CHECK(all.force_normal[0][1] / all.normal_force == Approx(0.0).margin(1e-14));
  const auto m = fabric_measures(all, 2, 1);
  CHECK(m.a == Approx(0.0).margin(1e-13));
  CHECK(m.a_force == Approx(0.5).margin(1e-13));
  CHECK(m.a_n == Approx(0.5).margin(1e-13));
  CHECK(m.a_t == Approx(0.2).margin(1e-13));
  CHECK(std::fabs(std::sin(m.theta_n)) < 1e-12);  // the force's major direction is x
  CHECK(std::fabs(std::sin(m.theta_t)) < 1e-12);

  // Rose: n and -n fold into one of 36 bins of 5 degrees: two contacts per bin, at the bin's
  // middle angle, with mean fn 1 + 0.5 cos 2 theta.
  const RoseHistogram rose = fabric.rose(ring.particles, ring.contacts, ring.joints);
  REQUIRE(rose.bins() == 36);
  for (int k = 0; k < 36; ++k) {
    INFO("bin " << k);
    CHECK(rose.count[kAllContacts][k] == 2);
    CHECK(rose.normal_force_sum[kAllContacts][k] / 2 == Approx(1.0 + 0.5 * std::cos(2 * (k + 0.5) * kPi / 36)).margin(1e-12));
  }
}

TEST_CASE("a hand-built 3D set with known forces gives the analytic force tensor", "[fabric]") {
  // Six contacts along +-x, +-y, +-z around particle 0: fn = 1 on the lateral ones, 3 on the axial
  // ones, and on the axial ones a shear force s along x. F = I/3; sum fn n n = diag(2, 2, 6),
  // sum fn = 10, so H = diag(0.2, 0.2, 0.6): a_force = (15 x 0.6 - 5)/2 = 2; T_xz = 2 (s/2) / 10.
  const double s = 0.4;
  std::vector<std::array<double, 3>> x = {{0, 0, 0}};
  std::vector<std::array<int, 2>> pairs;
  std::vector<std::array<double, 3>> force;
  for (int axis = 0; axis < 3; ++axis)
    for (double sign : {1.0, -1.0}) {
      std::array<double, 3> n{0, 0, 0};
      n[axis] = sign;
      x.push_back({2e-4 * n[0], 2e-4 * n[1], 2e-4 * n[2]});
      pairs.push_back({0, static_cast<int>(x.size()) - 1});
      const double fn = axis == 2 ? 3.0 : 1.0;
      force.push_back({fn * n[0] + (axis == 2 ? sign * s : 0.0), fn * n[1], fn * n[2]});
    }
  auto set = hand_contacts<3>(x, pairs, force, std::vector<int>(6, 1), std::vector<int>(6, 1));
  ContactFabric<3> fabric(36, 2);
  const auto sums = fabric.sums(set.particles, set.contacts, set.joints);
  const FabricSums& b = sums[kBondedContacts];
  REQUIRE(b.count == 6);
  CHECK(sums[kUnbondedContacts].count == 0);
  const double h[3] = {0.2, 0.2, 0.6};
  for (int i = 0; i < 3; ++i) {
    CHECK(b.normal_normal[i][i] == Approx(2.0).margin(1e-14));
    CHECK(b.force_normal[i][i] / b.normal_force == Approx(h[i]).margin(1e-14));
  }
  CHECK(b.shear_normal[0][2] / b.normal_force == Approx(s / 10).margin(1e-14));
  CHECK(b.shear_normal[2][0] / b.normal_force == Approx(s / 10).margin(1e-14));
  const auto m = fabric_measures(b, 3, 2);
  CHECK(m.a == Approx(0.0).margin(1e-13));
  CHECK(m.a_force == Approx(2.0).margin(1e-13));
  CHECK(m.a_n == Approx(2.0).margin(1e-13));
  CHECK(m.mean_normal_force == Approx(10.0 / 6));
  // The rose folds -z onto +z (theta bin 0, with fn 3 each) and puts +-x, +-y in the last theta
  // bin (theta = 90 degrees), +x at beta 0.
  const RoseHistogram rose = fabric.rose(set.particles, set.contacts, set.joints);
  REQUIRE(rose.theta_bins == 9);
  CHECK(rose.count[kBondedContacts][0] == 2);
  CHECK(rose.count[kBondedContacts][8 * 36] == 1);  // +x: beta 0
  double last_ring = 0;
  for (int k = 8 * 36; k < 9 * 36; ++k) last_ring += rose.count[kBondedContacts][k];
  CHECK(last_ring == 4);
  CHECK(rose.normal_force_sum[kBondedContacts][0] == Approx(6.0));
}

TEMPLATE_TEST_CASE_SIG("the device reduction over a contact store equals the host formula per class", "[fabric]",
                       ((int Dim), Dim), 2, 3) {
  // 2500 contacts: three blocks of the fixed-block sum. Every fourth does not touch; joints
  // with a bonded element, joints without, and plain contacts mixed.
  const int m = 2500;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<std::array<double, 3>> x, force;
  std::vector<std::array<int, 2>> pairs;
  std::vector<int> touching, joint;
  FabricSums expected[kFabricClasses];
  for (int c = 0; c < m; ++c) {
    std::array<double, 3> xa{u(rng), u(rng), Dim == 3 ? u(rng) : 0.0}, d{u(rng), u(rng), Dim == 3 ? u(rng) : 0.0};
    std::array<double, 3> xb;
    for (int k = 0; k < 3; ++k) xb[k] = xa[k] + 1e-3 * d[k];
    x.push_back(xa);
    x.push_back(xb);
    pairs.push_back({2 * c, 2 * c + 1});
    force.push_back({u(rng), u(rng), Dim == 3 ? u(rng) : 0.0});
    touching.push_back(c % 4 != 0);
    joint.push_back(c % 3 - 1);
    if (!touching.back()) continue;
    // The host formula, from the same doubles.
    double n[3] = {0, 0, 0}, length = 0;
    for (int k = 0; k < Dim; ++k) length += (xb[k] - xa[k]) * (xb[k] - xa[k]);
    length = std::sqrt(length);
    double fn = 0;
    for (int k = 0; k < Dim; ++k) {
      n[k] = (xb[k] - xa[k]) / length;
      fn += force.back()[k] * n[k];
    }
    double ft[3] = {0, 0, 0};
    for (int k = 0; k < Dim; ++k) ft[k] = force.back()[k] - fn * n[k];
    const int cls = joint.back() == 1 ? kBondedContacts : kUnbondedContacts;
    add_contact(expected[cls], Dim, n, fn, ft);
    add_contact(expected[kAllContacts], Dim, n, fn, ft);
  }
  auto set = hand_contacts<Dim>(x, pairs, force, touching, joint);
  ContactFabric<Dim> fabric(36, Dim - 1);
  const auto sums = fabric.sums(set.particles, set.contacts, set.joints);
  // Terms are at most |f| <= sqrt(3) N; summed in another order their round-off stays below
  // m x sum |term| x eps ~ 2500 x 4400 x 2.2e-16 = 2.4e-9.
  const double margin = 2.4e-9;
  for (int cls = 0; cls < kFabricClasses; ++cls) {
    INFO(fabric_class_name(cls));
    CHECK(sums[cls].count == expected[cls].count);
    CHECK(sums[cls].normal_force == Approx(expected[cls].normal_force).margin(margin));
    for (int i = 0; i < Dim; ++i)
      for (int j = 0; j < Dim; ++j) {
        CHECK(sums[cls].normal_normal[i][j] == Approx(expected[cls].normal_normal[i][j]).margin(margin));
        CHECK(sums[cls].force_normal[i][j] == Approx(expected[cls].force_normal[i][j]).margin(margin));
        CHECK(sums[cls].shear_normal[i][j] == Approx(expected[cls].shear_normal[i][j]).margin(margin));
      }
  }
  CHECK(sums[kBondedContacts].count == 625);    // touching and c % 3 == 2: 1875 / 3
  CHECK(sums[kUnbondedContacts].count == 1250);
}

namespace {

// Kokkos tool callbacks: every allocation label and kernel name while a run is watched.
std::set<std::string>& seen_labels() {
  static std::set<std::string> labels;
  return labels;
}
void on_allocate(Kokkos_Profiling_SpaceHandle, const char* label, const void*, uint64_t) { seen_labels().insert(label); }
void on_kernel(const char* name, uint32_t, uint64_t* id) {
  seen_labels().insert(name);
  *id = 0;
}

Scene tiny_packing(bool fabric) {
  Scene s;
  s.dimension = 2;
  s.seed = 4;
  s.specimen.width = 0.005;
  s.specimen.height = 0.010;
  s.specimen.porosity = 0.2;
  s.specimen.expansion_steps = 300;
  s.specimen.max_relax_steps = 300;
  s.fabric.enabled = fabric;
  s.output.file = testing::scratch(fabric ? "fabric_on.h5" : "fabric_off.h5").string();
  return s;
}

std::set<std::string> labels_of_run(const Scene& scene) {
  seen_labels().clear();
  Kokkos::Tools::Experimental::set_allocate_data_callback(on_allocate);
  Kokkos::Tools::Experimental::set_begin_parallel_for_callback(on_kernel);
  RunOptions quiet;
  quiet.quiet = true;
  run_scene(scene, quiet);
  Kokkos::Tools::Experimental::set_allocate_data_callback(nullptr);
  Kokkos::Tools::Experimental::set_begin_parallel_for_callback(nullptr);
  return seen_labels();
}

bool any_fabric(const std::set<std::string>& labels) {
  for (const auto& l : labels)
    if (l.rfind("fabric", 0) == 0) return true;
  return false;
}

}  // namespace

TEST_CASE("fabric off launches no fabric kernel, allocates nothing for it and writes no fabric table", "[fabric]") {
  const Scene off = tiny_packing(false), on = tiny_packing(true);
  CHECK_FALSE(any_fabric(labels_of_run(off)));
  CHECK_THROWS(testing::read_column(off.output.file, "/fabric_rose/bin"));
  // The same run with fabric on: its kernel and scratch appear, and a rose at each of the two
  // frames (first and last).
  const auto labels = labels_of_run(on);
  CHECK(labels.count("fabric_rose") == 1);
  CHECK(testing::read_column(on.output.file, "/fabric_rose/bin").size() == 2 * 36);
  std::filesystem::remove(off.output.file);
  std::filesystem::remove(on.output.file);
}

TEST_CASE("small bonded 2D and 3D tests with fabric on write a fabric row per sample and a summary trace", "[fabric]") {
  for (int dimension : {2, 3}) {
    INFO(dimension << "D");
    Scene s = tiny_packing(true);
    if (dimension == 3) {
      s.dimension = 3;
      s.specimen.shape = "cylinder";
      s.specimen.width = 0.010;
      s.specimen.height = 0.012;
      s.specimen.mean_radius = 0.8e-3;
      s.specimen.porosity = 0.43;
    }
    s.flat_joint.enabled = true;
    s.flat_joint.bonded_fraction = 0.8;
    s.loading.mode = "uniaxial";
    s.loading.max_axial_strain = dimension == 2 ? 0.01 : 0.004;  // 3D: rows, not failure, are checked
    s.output.sample_interval = 100;
    s.fabric.interval = 2;
    RunOptions quiet;
    quiet.quiet = true;
    const RunSummary summary = run_scene(s, quiet);
    const auto samples = testing::read_column(s.output.file, "/time_series/step");
    const auto rows = testing::read_column(s.output.file, "/fabric/step");
    // One row at the start of loading, one every second sample, one at the end when the last
    // sample had none.
    CHECK(rows.size() == 1 + samples.size() / 2 + samples.size() % 2);
    const auto all = testing::read_column(s.output.file, "/fabric/all_count");
    const auto bonded = testing::read_column(s.output.file, "/fabric/bonded_count");
    const auto unbonded = testing::read_column(s.output.file, "/fabric/unbonded_count");
    for (size_t k = 0; k < all.size(); ++k) CHECK(all[k] == bonded[k] + unbonded[k]);
    const auto eigenvalue = testing::read_column(s.output.file, "/fabric/all_F1");
    CHECK(eigenvalue.back() > 1.0 / dimension);  // the largest eigenvalue of a trace-1 tensor
    CHECK(testing::read_column(s.output.file, "/fabric_rose/bin").size() ==
          2 * static_cast<size_t>(dimension == 2 ? 36 : 36 * 9));
    REQUIRE(summary.fabric.enabled);
    CHECK(std::isfinite(summary.fabric.start.a[kAllContacts]));
    CHECK(std::isfinite(summary.fabric.end.a[kAllContacts]));
    if (dimension == 3) CHECK(std::isfinite(summary.fabric.end.b[kAllContacts]));
    CHECK(summary.fabric.start.axial_strain == 0.0);
    CHECK_THAT(format_summary(summary), Catch::Contains("fabric (start / peak / end"));
    std::filesystem::remove(s.output.file);
  }
}
