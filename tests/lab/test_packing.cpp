#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "lab/packing.hpp"
#include "io/scene.hpp"

using namespace fjdem;

namespace {

Scene small_scene(int dimension) {
  Scene s;
  s.dimension = dimension;
  s.seed = 42;
  if (dimension == 2) {
    s.specimen.shape = "rectangle";
    s.specimen.width = 0.010;
    s.specimen.height = 0.020;
    s.specimen.mean_radius = 0.42e-3;
    s.specimen.porosity = 0.19;
  } else {
    s.specimen.shape = "cylinder";
    s.specimen.width = 0.010;
    s.specimen.height = 0.020;
    s.specimen.mean_radius = 0.8e-3;
    s.specimen.porosity = 0.43;
  }
  return s;
}

// Solid volume with the lens of every overlap counted once (brute force over pairs).
double overlap_corrected_solid(const SpecimenData& sp) {
  const int d = sp.dimension;
  double solid = 0.0;
  for (size_t i = 0; i < sp.count(); ++i) {
    const double r = sp.radius[i];
    solid += d == 2 ? M_PI * r * r : 4.0 / 3.0 * M_PI * r * r * r;
  }
  for (size_t i = 0; i < sp.count(); ++i)
    for (size_t j = i + 1; j < sp.count(); ++j) {
      double dist2 = 0;
      for (int k = 0; k < d; ++k) {
        const double dx = sp.x[i * d + k] - sp.x[j * d + k];
        dist2 += dx * dx;
      }
      const double a = sp.radius[i], b = sp.radius[j], l = std::sqrt(dist2);
      if (l >= a + b) continue;
      if (d == 2) {
        const double alpha = std::acos((l * l + a * a - b * b) / (2 * l * a));
        const double beta = std::acos((l * l + b * b - a * a) / (2 * l * b));
        solid -= a * a * (alpha - 0.5 * std::sin(2 * alpha)) + b * b * (beta - 0.5 * std::sin(2 * beta));
      } else {
        const double h = a + b - l;
        solid -= M_PI * h * h * (l * l + 2 * l * (a + b) - 3 * (a - b) * (a - b)) / (12 * l);
      }
    }
  return solid;
}

template <int Dim>
void packs_to_target() {
  const Scene scene = small_scene(Dim);
  Progress quiet(false, 1.0);
  const SpecimenData a = pack_specimen<Dim>(scene, quiet);
  REQUIRE(a.count() > 150);
  // Walls servo to the locked-in stress; a frictionless packing this small (~12 diameters
  // across) jams near porosity 0.19 (2D) and 0.43 (3D cylinder, seen), so these targets are reachable.
  INFO("porosity " << a.porosity << " overlap " << a.mean_overlap_ratio << " stress " << a.locked_in_stress << " n " << a.count());
  CHECK(std::fabs(a.porosity - scene.specimen.porosity) < 0.01);
  // The target is met by the particles, not by overlaps: the overlap-corrected porosity too.
  const double container = Dim == 2 ? a.width * a.height : M_PI * 0.25 * a.width * a.width * a.height;
  REQUIRE(a.height > 0.9 * scene.specimen.height);
  const double true_porosity = 1.0 - overlap_corrected_solid(a) / container;
  CHECK(std::fabs(true_porosity - scene.specimen.porosity) < 0.01);
  CHECK(a.mean_overlap_ratio < 0.01);
  CHECK(a.coordination > (Dim == 2 ? 3.0 : 4.0));  // a connected, jammed packing
  CHECK(a.locked_in_stress == Approx(scene.specimen.locked_in_stress).epsilon(0.05));

  // Every particle inside the container.
  for (size_t i = 0; i < a.count(); ++i) {
    const double z = a.x[i * Dim + Dim - 1];
    REQUIRE(z > 0.0);
    REQUIRE(z < a.height);
  }

  // Bit-identical for one seed.
  const SpecimenData b = pack_specimen<Dim>(scene, quiet);
  REQUIRE(a.x.size() == b.x.size());
  CHECK(std::memcmp(a.x.data(), b.x.data(), a.x.size() * sizeof(double)) == 0);
  CHECK(std::memcmp(a.radius.data(), b.radius.data(), a.radius.size() * sizeof(double)) == 0);
}

}  // namespace

TEST_CASE("a 2D packing reaches its target porosity, relaxed, and repeats bit for bit", "[packing][2d]") {
  packs_to_target<2>();
}

TEST_CASE("a 3D cylinder packing reaches its target porosity, relaxed, and repeats bit for bit", "[packing][3d]") {
  packs_to_target<3>();
}

TEST_CASE("a 3D prism packs inside its six walls to a small locked-in stress", "[packing][3d]") {
  Scene s = small_scene(3);
  s.specimen.shape = "prism";
  s.specimen.depth = 0.010;
  s.specimen.porosity = 0.42;
  Progress quiet(false, 1.0);
  const SpecimenData a = pack_specimen<3>(s, quiet);
  // Jams near the cylinder's porosity (seen: 0.4276 for a 0.42 target).
  CHECK(std::fabs(a.porosity - s.specimen.porosity) < 0.01);
  CHECK(a.locked_in_stress == Approx(s.specimen.locked_in_stress).epsilon(0.05));
  for (size_t i = 0; i < a.count(); ++i)
    for (int k = 0; k < 3; ++k) {
      const double extent = k == 0 ? a.width : (k == 1 ? a.depth : a.height);
      REQUIRE(a.x[i * 3 + k] > 0.0);
      REQUIRE(a.x[i * 3 + k] < extent);
    }
}

TEST_CASE("radii are drawn uniformly in [Rmin, Rmax] with the scene's ratio and mean", "[packing]") {
  Scene s = small_scene(2);
  s.specimen.width = 0.05;
  s.specimen.height = 0.1;
  const auto radii = draw_radii(s);
  const double r_min = 2 * s.specimen.mean_radius / (1 + s.specimen.radius_ratio);
  double sum = 0, lo = 1, hi = 0;
  for (double r : radii) {
    sum += r;
    lo = std::min(lo, r);
    hi = std::max(hi, r);
  }
  // ~7000 samples: the mean is within a few standard errors (0.1 % of the mean).
  CHECK(sum / radii.size() == Approx(s.specimen.mean_radius).epsilon(0.005));
  // The porosity scale factor moves the bounds by well under 0.1 %.
  CHECK(lo >= 0.999 * r_min);
  CHECK(hi <= 1.001 * s.specimen.radius_ratio * r_min);
  CHECK(hi / lo == Approx(s.specimen.radius_ratio).epsilon(0.01));
}

TEST_CASE("sorting along the space-filling curve permutes the particles, keeps each centre with its radius and "
          "brings neighbours together in memory", "[packing]") {
  // Random centres in a cube of side 1 and radii that name their centre (r = x0 / 1000), in the
  // random order packing inserts them.
  SpecimenData sp;
  sp.dimension = 3;
  const int n = 4096;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) sp.x.push_back(u(rng));
    sp.radius.push_back(sp.x[3 * i] / 1000.0);
  }
  // Mean index distance between each particle and its nearest neighbour.
  const auto neighbour_index_distance = [n](const SpecimenData& s) {
    double total = 0.0;
    for (int i = 0; i < n; ++i) {
      double best = 1e300;
      int nearest = i;
      for (int j = 0; j < n; ++j) {
        if (j == i) continue;
        double d2 = 0.0;
        for (int k = 0; k < 3; ++k) d2 += (s.x[3 * i + k] - s.x[3 * j + k]) * (s.x[3 * i + k] - s.x[3 * j + k]);
        if (d2 < best) best = d2, nearest = j;
      }
      total += std::abs(nearest - i);
    }
    return total / n;
  };
  SpecimenData sorted = sp;
  sort_along_space_filling_curve(sorted);
  REQUIRE(sorted.count() == sp.count());
  // The same pairs (centre, radius), each once.
  std::vector<std::array<double, 4>> before, after;
  for (int i = 0; i < n; ++i) {
    before.push_back({sp.x[3 * i], sp.x[3 * i + 1], sp.x[3 * i + 2], sp.radius[i]});
    after.push_back({sorted.x[3 * i], sorted.x[3 * i + 1], sorted.x[3 * i + 2], sorted.radius[i]});
    CHECK(sorted.radius[i] == sorted.x[3 * i] / 1000.0);
  }
  std::sort(before.begin(), before.end());
  std::sort(after.begin(), after.end());
  CHECK(before == after);
  // In random order a nearest neighbour is n / 3 entries away on average; along the curve most
  // are in the same or the next few cells of the curve.
  const double random_distance = neighbour_index_distance(sp), curve_distance = neighbour_index_distance(sorted);
  INFO("mean index distance to the nearest neighbour: random " << random_distance << ", curve " << curve_distance);
  CHECK(random_distance > 0.25 * n);
  CHECK(curve_distance < 0.05 * n);
  // Sorting again changes nothing: the order depends only on the positions.
  SpecimenData again = sorted;
  sort_along_space_filling_curve(again);
  CHECK(again.x == sorted.x);
}
