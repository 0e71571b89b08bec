// Particles against the membrane's facets (kernels/membrane_contact.hpp) and the exchange with
// the FEM (coupling/membrane_coupling.hpp).
#include <catch2/catch.hpp>

#include <cmath>
#include <memory>
#include <random>

#include "core/simulation.hpp"
#include "coupling/membrane_coupling.hpp"
#include "kernels/membrane_contact.hpp"
#include "tests/spaces.hpp"
#include "tests/support.hpp"

using namespace fjdem;

namespace {

Vec<3> vec3(double x, double y, double z) { return {{x, y, z}}; }

// A square patch in the plane z = 0 facing +z (its outward normal is -z), side `side`, centred
// on the origin, n x n quads, boundary fixed; pre-stretched by `stretch` (equibiaxial).
Membrane<3> drum(double side, int n, const MembraneMaterial& material, double stretch) {
  const double reference = side / (1.0 + stretch);
  const auto mesh = flat_membrane_patch({-0.5 * reference, -0.5 * reference, 0.0}, {0.0, reference, 0.0},
                                        {reference, 0.0, 0.0}, n, n);
  Membrane<3> membrane(mesh, material);
  membrane.x() = (1.0 + stretch) * mesh.reference;
  return membrane;
}

// A contact force f at the point of a facet (corners `corner`) closest to p, split onto the corners.
template <int Dim>
struct FacetSplit {
  FacetPoint<Dim> closest;
  Vec<Dim> share[Dim];
};

template <int Dim>
struct FacetCorners {  // a lambda captures arrays inside a struct only
  Vec<Dim> at[Dim];
};

template <int Dim, class Space>
FacetSplit<Dim> split_on(const Vec<Dim> (&corners)[Dim], const Vec<Dim>& p, const Vec<Dim>& f) {
  FacetCorners<Dim> c;
  for (int a = 0; a < Dim; ++a) c.at[a] = corners[a];
  return testing::run_on<Space>(KOKKOS_LAMBDA() {
    FacetSplit<Dim> out;
    out.closest = closest_point_on_facet<Dim>(p, c.at);
    for (int a = 0; a < Dim; ++a) out.share[a] = vertex_share<Dim>(out.closest, a, f);
    return out;
  });
}

}  // namespace

TEMPLATE_LIST_TEST_CASE("the barycentric split of a facet contact force conserves force and moment", "[membrane]",
                        testing::EnabledSpaces) {
  INFO("execution space " << TestType::name());
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Vec<3> corner[3] = {vec3(u(rng), u(rng), u(rng)), vec3(u(rng), u(rng), u(rng)), vec3(u(rng), u(rng), u(rng))};
    const Vec<3> p = vec3(2 * u(rng), 2 * u(rng), 2 * u(rng));
    const Vec<3> f = vec3(u(rng), u(rng), u(rng));
    const FacetSplit<3> split = split_on<3, TestType>(corner, p, f);
    const FacetPoint<3>& q = split.closest;
    Vec<3> total = Vec<3>::zero(), moment = Vec<3>::zero();
    double weights = 0.0;
    for (int a = 0; a < 3; ++a) {
      total += split.share[a];
      moment += cross(corner[a], split.share[a]);
      weights += q.weight[a];
      CHECK(q.weight[a] >= -1e-15);  // the closest point lies on the triangle
    }
    const Vec<3> expected_moment = -1.0 * cross(q.point, f);  // the reaction at the contact point
    // Round-off of a few products of O(1) numbers.
    CHECK(weights == Approx(1.0).margin(1e-14));
    for (int k = 0; k < 3; ++k) {
      CHECK(total[k] == Approx(-f[k]).margin(1e-14));
      CHECK(moment[k] == Approx(expected_moment[k]).margin(1e-13));
    }
  }
  // A segment (2D).
  const Vec<2> a = {{0.1, 0.2}}, b = {{0.9, -0.4}};
  const Vec<2> ends[2] = {a, b};
  const Vec<2> f = {{0.7, -1.3}};
  const FacetSplit<2> split = split_on<2, TestType>(ends, Vec<2>{{0.3, 0.5}}, f);
  const FacetPoint<2>& q = split.closest;
  const Vec<2> total = split.share[0] + split.share[1];
  const double moment = cross(a, split.share[0])[0] + cross(b, split.share[1])[0];
  CHECK(total[0] == Approx(-f[0]).margin(1e-15));
  CHECK(total[1] == Approx(-f[1]).margin(1e-15));
  CHECK(moment == Approx(-cross(q.point, f)[0]).margin(1e-15));
}

TEST_CASE("the facet forces on the particles are minus the nodal forces on the membrane every coupling step",
          "[membrane]") {
  const double r = 1e-3;
  // Nine particles pressed into a soft patch, moving, some between nodes, some over them.
  std::vector<std::array<double, 3>> x, v;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      x.push_back({(i - 1) * 2.3e-3 + 0.2e-3 * j, (j - 1) * 2.2e-3, r - 1e-7});
      v.push_back({0.01 * (i - 1), -0.02 * (j - 1), -0.05});
    }
  auto p = testing::make_particles<3>(x, v, r);
  SimulationConfig config;
  config.law.modulus = 1e7;  // soft contacts: a long contact, many coupling steps
  config.law.friction = 0.5;
  config.gravity[2] = -9.81;  // keeps them on the membrane
  Simulation<3> sim(p, WallSet<3>{}, config);
  MembraneMaterial rubber;
  MembraneCouplingConfig coupling;
  coupling.friction = 0.5;
  auto membrane = std::make_shared<MembraneCoupling<3>>(drum(0.012, 6, rubber, 0.05), coupling);
  sim.attach_membrane(membrane);
  int touching = 0;
  for (int s = 0; s < 300; ++s) {
    sim.step();
    touching += sim.membrane_load().normal_force > 0.0;
    const auto& nodal = membrane->nodal_contact_force();
    const Vec<3> on_particles = sim.membrane_load().force;
    const double scale = std::max(1e-30, norm(on_particles));
    for (int k = 0; k < 3; ++k) {
      // Sums of the same products in two orders: round-off.
      REQUIRE(on_particles[k] == Approx(-nodal.row(k).sum()).margin(1e-12 * scale));
    }
  }
  CHECK(membrane->counters().coupling_steps == 300);
  // One copy each way per coupling step (and one download at the attach).
  CHECK(membrane->counters().uploads == 300 + 1);
  CHECK(membrane->counters().downloads == 300 + 1);
  CHECK(touching > 150);  // the particles were in contact for most of the steps checked
}

namespace {

struct Bounce {
  double duration = 0;  // s
  double rebound = 0;   // m/s, vertical speed after
};

// A sphere dropped at v0 on the plane z = 0 (a rigid wall, or a membrane patch there).
Bounce bounce(bool on_membrane) {
  const double r = 1e-3, v0 = 0.1;
  auto p = testing::make_particles<3>({{0.0, 0.0, r + 1e-6}}, {{0.0, 0.0, -v0}}, r);
  SimulationConfig config;
  config.law.modulus = 1e7;  // kn = 1.05e4 N/m
  const double m = 2500.0 * particle_volume<3>(r);
  const double kn = wall_normal_stiffness<3>(r, config.law);
  const double contact_time = kPi * std::sqrt(m / kn);
  config.fixed_dt = contact_time / 400;
  WallSet<3> walls;
  if (!on_membrane) {
    walls.count = 1;
    walls.wall[0].normal[2] = 1.0;
  }
  Simulation<3> sim(p, walls, config);
  if (on_membrane) {
    MembraneMaterial steel;
    steel.thickness = 1e-3;
    steel.modulus = 2e11;
    steel.poisson = 0.3;
    steel.density = 7800.0;
    // A drum pre-stretched by 1e-3: tension 3e5 N/m, a point stiffness some 100 x kn.
    sim.attach_membrane(std::make_shared<MembraneCoupling<3>>(drum(0.01, 8, steel, 1e-3), MembraneCouplingConfig{}));
  }
  Bounce out;
  double first = -1, last = -1;
  while (sim.time() < 3 * contact_time) {
    sim.step();
    const double normal = on_membrane ? sim.membrane_load().normal_force : sim.wall_loads()[0].normal_force;
    if (normal > 0 && on_membrane && std::getenv("FJDEM_DEBUG_BOUNCE"))
      std::printf("t %g normal %g stiffness %g\n", sim.time(), normal, sim.membrane_load().stiffness);
    if (normal > 0) {
      if (first < 0) first = sim.time();
      last = sim.time();
    }
  }
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
  out.duration = last - first + config.fixed_dt;
  out.rebound = v(0, 2);
  return out;
}

}  // namespace

TEST_CASE("a particle bounces off a stiff membrane patch as off a rigid plane wall", "[membrane]") {
  const Bounce wall = bounce(false), membrane = bounce(true);
  const double r = 1e-3, m = 2500.0 * particle_volume<3>(r);
  ContactLaw law;
  law.modulus = 1e7;
  const double contact_time = kPi * std::sqrt(m / wall_normal_stiffness<3>(r, law));
  // The rigid wall: the half period of the contact spring (time discretisation, 1/400 of it).
  CHECK(wall.duration == Approx(contact_time).epsilon(0.01));
  CHECK(wall.rebound == Approx(0.1).epsilon(0.005));
  // The drum's point stiffness is some 100 x kn, so the springs in series are 1 % softer: the
  // contact lasts about 0.5 % longer; its vibration takes a little of the energy. 2 % each.
  CHECK(membrane.duration == Approx(wall.duration).epsilon(0.02));
  CHECK(membrane.rebound == Approx(wall.rebound).epsilon(0.02));
}
