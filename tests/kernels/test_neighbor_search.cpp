#include <catch2/catch.hpp>

#include <algorithm>
#include <random>
#include <set>
#include <utility>

#include "kernels/neighbor_search.hpp"

using namespace fjdem;

namespace {

// The time loop's rebuild decision: the excursion read back, then a build when it needs one.
template <int Dim>
bool update_if_needed(NeighborSearch<Dim>& search, const Particles<Dim>& p, ContactStore<Dim>& contacts) {
  Kokkos::View<double> worst("worst");
  search.max_excursion(p, worst);
  double excursion = 0.0;
  Kokkos::deep_copy(excursion, worst);
  if (!search.needs_build(p, excursion)) return false;
  search.build(p, contacts);
  return true;
}

template <int Dim>
Particles<Dim> random_particles(int n, double box, double r_min, double r_max, unsigned seed) {
  Particles<Dim> p(n);
  auto x = Kokkos::create_mirror_view(p.x);
  auto r = Kokkos::create_mirror_view(p.radius);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> pos(0.0, box), rad(r_min, r_max);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < Dim; ++k) x(i, k) = pos(rng);
    r(i) = rad(rng);
  }
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.radius, r);
  return p;
}

template <int Dim>
std::set<std::pair<int, int>> brute_force_pairs(const Particles<Dim>& p, double reach) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  auto r = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.radius);
  std::set<std::pair<int, int>> pairs;
  for (int i = 0; i < p.count; ++i)
    for (int j = i + 1; j < p.count; ++j) {
      double d2 = 0;
      for (int k = 0; k < Dim; ++k) d2 += (x(i, k) - x(j, k)) * (x(i, k) - x(j, k));
      const double cut = r(i) + r(j) + reach;
      if (d2 < cut * cut) pairs.insert({i, j});
    }
  return pairs;
}

template <int Dim>
std::vector<std::pair<int, int>> listed_pairs(const ContactStore<Dim>& s) {
  auto first = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), s.first);
  auto second = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), s.second);
  std::vector<std::pair<int, int>> pairs;
  for (int c = 0; c < s.count; ++c) pairs.push_back({first(c), second(c)});
  return pairs;
}

template <int Dim>
void move_randomly(Particles<Dim>& p, double amplitude, unsigned seed) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> d(-amplitude, amplitude);
  for (int i = 0; i < p.count; ++i)
    for (int k = 0; k < Dim; ++k) x(i, k) += d(rng) / std::sqrt(double(Dim));
  Kokkos::deep_copy(p.x, x);
}

template <int Dim>
void check_against_brute_force() {
  const int n = 10000;
  const double r_min = 1e-3, r_max = 1.66e-3;
  // Box size so that particles overlap and crowd (solid fraction above 1 counting overlaps).
  const double box = Dim == 2 ? 0.2 : 0.045;
  auto p = random_particles<Dim>(n, box, r_min, r_max, 11);
  const double skin = 0.3e-3, range = 0.2e-3;
  NeighborSearch<Dim> search(skin, range);
  ContactStore<Dim> contacts;
  search.build(p, contacts);

  // Exactly the brute-force pairs, listed once, rows sorted.
  const auto expected = brute_force_pairs(p, range + skin);
  auto listed = listed_pairs(contacts);
  REQUIRE(listed.size() == expected.size());
  REQUIRE(std::is_sorted(listed.begin(), listed.end()));
  REQUIRE(std::set<std::pair<int, int>>(listed.begin(), listed.end()) == expected);
  REQUIRE(expected.size() > static_cast<size_t>(n));  // the test is not vacuous

  // Small moves (< skin/2 in total): no rebuild, and every pair within `range` is still listed.
  move_randomly(p, 0.4 * skin, 12);
  REQUIRE_FALSE(update_if_needed(search, p, contacts));
  const auto within_range = brute_force_pairs(p, range);
  const auto still = listed_pairs(contacts);
  const std::set<std::pair<int, int>> still_set(still.begin(), still.end());
  for (const auto& pr : within_range) REQUIRE(still_set.count(pr) == 1);

  // A large move forces a rebuild that again equals brute force, and matches old pairs.
  const auto before = listed_pairs(contacts);
  move_randomly(p, 2.0 * skin, 13);
  REQUIRE(update_if_needed(search, p, contacts));
  const auto rebuilt = listed_pairs(contacts);
  REQUIRE(std::set<std::pair<int, int>>(rebuilt.begin(), rebuilt.end()) == brute_force_pairs(p, range + skin));
  auto previous = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), contacts.previous_index);
  int matched = 0;
  for (size_t c = 0; c < rebuilt.size(); ++c) {
    if (previous(c) < 0) {
      REQUIRE_FALSE(std::binary_search(before.begin(), before.end(), rebuilt[c]));
      continue;
    }
    REQUIRE(before[previous(c)] == rebuilt[c]);
    ++matched;
  }
  REQUIRE(matched > 0);

  // Gather lists: every contact appears once on each side, sorted.
  auto start = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), contacts.particle_start);
  auto entries = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), contacts.particle_entries);
  std::vector<int> seen(2 * contacts.count, 0);
  for (int i = 0; i < n; ++i)
    for (int e = start(i); e < start(i + 1); ++e) {
      const int c = entries(e) >> 1;
      const auto pr = rebuilt[c];
      REQUIRE(((entries(e) & 1) ? pr.second : pr.first) == i);
      if (e > start(i)) REQUIRE(entries(e - 1) < entries(e));
      ++seen[entries(e)];
    }
  REQUIRE(std::all_of(seen.begin(), seen.end(), [](int s) { return s == 1; }));
}

}  // namespace

TEST_CASE("neighbour search lists exactly the brute-force pairs of 1e4 random disks, also after moves", "[neighbors][2d]") {
  check_against_brute_force<2>();
}

TEST_CASE("neighbour search lists exactly the brute-force pairs of 1e4 random spheres, also after moves", "[neighbors][3d]") {
  check_against_brute_force<3>();
}
