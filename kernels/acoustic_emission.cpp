// Acoustic emission on the device: the kernels of kernels/acoustic_emission.hpp, compiled once
// for Dim = 2 and 3.
#include "kernels/acoustic_emission.hpp"

#include <algorithm>
#include <new>
#include <string>
#include <vector>

#include "core/errors.hpp"
#include "core/state_archive.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace detail {

// Free slots popped from the end: slot 0 first. A free function because nvcc refuses device
// lambdas inside constructors.
template <class Events>
void init_free_slots(const Events& ev, int capacity) {
  Kokkos::parallel_for("ae_init", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    for (int s = 0; s < capacity; ++s) ev.free_list(s) = capacity - 1 - s;
    ev.counters(detail::kFree) = capacity;
  });
}

// Row `from_slot` of `from` into row `to_slot` of `to`: host Views of rank 1 to 3, slot first.
template <class From, class To>
void copy_slot(const From& from, int from_slot, const To& to, int to_slot) {
  constexpr int rank = static_cast<int>(From::rank);
  if constexpr (rank == 1) {
    to(to_slot) = from(from_slot);
  } else if constexpr (rank == 2) {
    for (size_t j = 0; j < from.extent(1); ++j) to(to_slot, j) = from(from_slot, j);
  } else {
    static_assert(rank == 3, "event fields have rank 1 to 3");
    for (size_t j = 0; j < from.extent(1); ++j)
      for (size_t k = 0; k < from.extent(2); ++k) to(to_slot, j, k) = from(from_slot, j, k);
  }
}

// A host View shaped like the event field `full`, with `rows` slots.
template <class View>
auto host_rows(const View& full, std::size_t rows) {
  using Rows = Kokkos::View<typename View::non_const_data_type, Kokkos::HostSpace>;
  constexpr int dynamic = static_cast<int>(Rows::rank_dynamic);
  if constexpr (dynamic == 1) return Rows("ae_rows", rows);
  else if constexpr (dynamic == 2) return Rows("ae_rows", rows, full.extent(1));
  else return Rows("ae_rows", rows, full.extent(1), full.extent(2));
}

// The first n entries of a device list.
inline std::vector<int> list_prefix(const Kokkos::View<int*>& list, long n) {
  auto host = mirror_on_host(Kokkos::subview(list, std::make_pair(0L, n)));
  return std::vector<int>(host.data(), host.data() + n);
}

// The slots a checkpoint saves a row for, in the order of its rows: the open events, then the
// closed ones not yet drained.
inline std::vector<int> slots_in_use(std::vector<int> active, const std::vector<int>& finished) {
  active.insert(active.end(), finished.begin(), finished.end());
  return active;
}

}  // namespace detail

template <int Dim>
void merge_cracks_into_events(const AeEventStore<Dim>& ev, const AeParams& params, const Particles<Dim>& p,
                              const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb, long step, double dt) {
  namespace d = detail;
  auto radius = p.radius;
  const int crack_capacity = cb.capacity;
  Kokkos::parallel_for("ae_merge_cracks", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    auto& counter = ev.counters;
    auto& pause = ev.merge_pause;
    if (counter(d::kOverflow) != 0) {  // the host stops the run at its next drain
      pause(d::kSourcesNeeded) = 0;
      return;
    }
    int first = 0, n = 0;
    if (pause(d::kSourcesNeeded) > 0) {
      // Again after the host grew the store: the closing and the sort were done, go on from the
      // crack that paused.
      pause(d::kSourcesNeeded) = 0;
      first = static_cast<int>(pause(d::kCracksMerged));
      n = static_cast<int>(pause(d::kCracksSorted));
    } else {
      // Close: an event is active while fewer than window_steps steps have passed since its last crack.
      int kept = 0;
      for (int i = 0; i < counter(d::kActive); ++i) {
        const int s = ev.active_list(i);
        if (step - ev.last_crack_step(s) >= ev.window_steps(s)) {
          ev.finished_list(counter(d::kFinished)++) = s;
        } else {
          ev.active_list(kept++) = s;
        }
      }
      counter(d::kActive) = kept;

      const int recorded = cb.count() < crack_capacity ? cb.count() : crack_capacity;
      const int from = static_cast<int>(counter(d::kCrackCursor));
      n = recorded - from;
      for (int k = 0; k < n; ++k) {
        const int slot = from + k;
        int j = k;
        while (j > 0 && crack_before<Dim>(cb, slot, ev.crack_order(j - 1))) {
          ev.crack_order(j) = ev.crack_order(j - 1);
          --j;
        }
        ev.crack_order(j) = slot;
      }
      counter(d::kCrackCursor) = recorded;
    }

    for (int k = first; k < n; ++k) {
      const int c = ev.crack_order(k);
      const int a = cb.where(c, 0), b = cb.where(c, 1);
      const double reach = params.merge_radius_factor * compat::max(radius(a), radius(b));
      Vec<Dim> position;
      for (int i = 0; i < Dim; ++i) position[i] = cb.position(c, i);
      // The nearest active centre within reach; ties go to the older event.
      int target = -1;
      double nearest = reach * reach;
      for (int i = 0; i < counter(d::kActive); ++i) {
        const int s = ev.active_list(i);
        const double cracks = ev.tension_cracks(s) + ev.shear_cracks(s);
        double d2 = 0.0;
        for (int q = 0; q < Dim; ++q) {
          const double dx = position[q] - ev.position_sum(s, q) / cracks;
          d2 += dx * dx;
        }
        if (d2 < nearest || (target < 0 && d2 == nearest)) {
          target = s;
          nearest = d2;
        }
      }
      if (target >= 0) {
        const int needed = ev.source_count(target) + new_sources<Dim>(ev, target, a, b);
        if (needed > ev.max_sources()) {
          pause(d::kSourcesNeeded) = needed;  // the host makes room and launches the merge again
          pause(d::kCracksMerged) = k;
          pause(d::kCracksSorted) = n;
          return;
        }
      }
      if (target < 0) {
        if (counter(d::kFree) == 0) {
          counter(d::kOverflow) |= d::kEventsFull;
          return;
        }
        target = ev.free_list(--counter(d::kFree));
        ev.id(target) = counter(d::kNextId)++;
        ev.first_step(target) = cb.step(c);
        ev.first_time(target) = cb.time(c);
        ev.peak_step(target) = cb.step(c);
        ev.peak_time(target) = cb.time(c);
        for (int q = 0; q < Dim; ++q) ev.position_sum(target, q) = 0.0;
        ev.tension_cracks(target) = ev.shear_cracks(target) = ev.source_count(target) = 0;
        for (int q = 0; q < kAeTensorSize; ++q) ev.best_tensor(target, q) = 0.0;
        ev.best_m0(target) = 0.0;
        ev.active_list(counter(d::kActive)++) = target;
      }
      for (int q = 0; q < Dim; ++q) ev.position_sum(target, q) += position[q];
      (cb.type(c) == kTensionCrack ? ev.tension_cracks(target) : ev.shear_cracks(target)) += 1;
      ev.last_crack_step(target) = step;
      int window = params.duration_steps;
      if (params.s_wave_speed > 0.0 && dt > 0.0) {
        const double steps = reach / (params.s_wave_speed * dt);
        window = static_cast<int>(steps);
        if (window < steps) ++window;  // ceil
        if (window < 1) window = 1;
      }
      ev.window_steps(target) = window;
      add_source<Dim>(ev, cs, target, a);
      add_source<Dim>(ev, cs, target, b);
    }
  });
}

template <int Dim>
void accumulate_moment_tensors(const AeEventStore<Dim>& ev, const Particles<Dim>& p, const ContactStore<Dim>& cs,
                               long step, double time) {
  namespace d = detail;
  constexpr int kPartners = kAeMaxPartners<Dim>;
  auto x = p.x;
  auto radius = p.radius;
  using Team = Kokkos::TeamPolicy<>::member_type;
  Kokkos::parallel_for("ae_event_tensors", Kokkos::TeamPolicy<>(ev.capacity, Kokkos::AUTO),
                       KOKKOS_LAMBDA(const Team& team) {
    const int i = team.league_rank();
    if (i >= ev.counters(d::kActive)) return;
    const int s = ev.active_list(i);
    const double cracks = ev.tension_cracks(s) + ev.shear_cracks(s);
    Vec<Dim> centre;
    for (int q = 0; q < Dim; ++q) centre[q] = ev.position_sum(s, q) / cracks;
    Kokkos::parallel_for(Kokkos::TeamThreadRange(team, ev.source_count(s)), [&](int k) {
      const int src = ev.source(s, k);
      double m[kAeTensorSize] = {0, 0, 0, 0, 0, 0};
      const int stored = ev.partner_count(s, k);
      unsigned long long matched = 0;  // bit j: stored contact j is still listed
      for (int e = cs.particle_start(src); e < cs.particle_start(src + 1); ++e) {
        const int c = cs.particle_entries(e) >> 1;
        const bool is_second = cs.particle_entries(e) & 1;
        const int other = is_second ? cs.first(c) : cs.second(c);
        Vec<Dim> df = load<Dim>(cs.force_on_second, c);
        if (is_second) df = -df;
        for (int j = 0; j < stored; ++j) {
          if (ev.partner(s, k * kPartners + j) != other) continue;
          for (int q = 0; q < Dim; ++q) df[q] -= ev.reference_force(s, k * kPartners + j, q);
          matched |= 1ull << j;
          break;
        }
        const int lo = src < other ? src : other, hi = src < other ? other : src;
        const Vec<Dim> point = d::contact_point<Dim>(load<Dim>(x, lo), radius(lo), load<Dim>(x, hi), radius(hi));
        add_force_dipole<Dim>(df, point - centre, m);
      }
      for (int j = 0; j < stored; ++j) {
        if (matched & (1ull << j)) continue;
        const int other = ev.partner(s, k * kPartners + j);
        Vec<Dim> df;
        for (int q = 0; q < Dim; ++q) df[q] = -ev.reference_force(s, k * kPartners + j, q);
        const int lo = src < other ? src : other, hi = src < other ? other : src;
        const Vec<Dim> point = d::contact_point<Dim>(load<Dim>(x, lo), radius(lo), load<Dim>(x, hi), radius(hi));
        add_force_dipole<Dim>(df, point - centre, m);
      }
      for (int q = 0; q < kAeTensorSize; ++q) ev.partial(s, k, q) = m[q];
    });
    team.team_barrier();
    // The partials in source order: the same sum on every backend and team size.
    Kokkos::single(Kokkos::PerTeam(team), [&]() {
      double m[kAeTensorSize] = {0, 0, 0, 0, 0, 0};
      for (int k = 0; k < ev.source_count(s); ++k)
        for (int q = 0; q < kAeTensorSize; ++q) m[q] += ev.partial(s, k, q);
      const double m0 = scalar_moment_of(m);
      if (m0 > ev.best_m0(s)) {
        ev.best_m0(s) = m0;
        for (int q = 0; q < kAeTensorSize; ++q) ev.best_tensor(s, q) = m[q];
        ev.peak_step(s) = step;
        ev.peak_time(s) = time;
      }
    });
  });
}

template <int Dim>
void grow_sources(AeEventStore<Dim>& ev, int sources) {
  constexpr int kPartners = kAeMaxPartners<Dim>;
  const int before = ev.max_sources();
  const auto all = Kokkos::ALL();
  const auto kept = std::make_pair(0, before), kept_pairs = std::make_pair(0, before * kPartners);
  Kokkos::View<int**> source("ae_source", ev.capacity, sources), partner_count("ae_partner_count", ev.capacity, sources);
  Kokkos::View<int**> partner("ae_partner", ev.capacity, sources * kPartners);
  Kokkos::View<double** [Dim]> reference_force("ae_reference_force", ev.capacity, sources * kPartners);
  Kokkos::deep_copy(Kokkos::subview(source, all, kept), ev.source);
  Kokkos::deep_copy(Kokkos::subview(partner_count, all, kept), ev.partner_count);
  Kokkos::deep_copy(Kokkos::subview(partner, all, kept_pairs), ev.partner);
  Kokkos::deep_copy(Kokkos::subview(reference_force, all, kept_pairs, all), ev.reference_force);
  ev.source = source;
  ev.partner_count = partner_count;
  ev.partner = partner;
  ev.reference_force = reference_force;
  ev.partial = Kokkos::View<double***>("ae_partial", ev.capacity, sources, kAeTensorSize);  // made anew each step
}

template <int Dim>
AcousticEmission<Dim>::AcousticEmission(const AeParams& params, int crack_capacity)
    : params_(params), events_(params.event_capacity, params.initial_sources, crack_capacity),
      pause_host_("ae_merge_pause_host", detail::kPauseCount) {
  detail::init_free_slots(events_, params.event_capacity);
}

template <int Dim>
template <class Visit>
void AcousticEmission<Dim>::for_each_event_field(Visit&& visit) const {
  const auto& e = events_;
  visit("id", e.id);
  visit("first_step", e.first_step);
  visit("last_crack_step", e.last_crack_step);
  visit("peak_step", e.peak_step);
  visit("first_time", e.first_time);
  visit("peak_time", e.peak_time);
  visit("window_steps", e.window_steps);
  visit("position_sum", e.position_sum);
  visit("tension_cracks", e.tension_cracks);
  visit("shear_cracks", e.shear_cracks);
  visit("source_count", e.source_count);
  visit("source", e.source);
  visit("partner_count", e.partner_count);
  visit("partner", e.partner);
  visit("reference_force", e.reference_force);
  visit("best_tensor", e.best_tensor);
  visit("best_m0", e.best_m0);
}

// Gathered on the host from full mirrors: checkpoints are rare, and the slots in use are
// scattered over the store.
template <int Dim>
void AcousticEmission<Dim>::save_checkpoint(StateWriter& w) const {
  namespace d = detail;
  const auto counters = mirror_on_host(events_.counters);
  w.view("counters", counters);
  const auto active = d::list_prefix(events_.active_list, counters(d::kActive));
  const auto finished = d::list_prefix(events_.finished_list, counters(d::kFinished));
  w.vector("active_list", active);
  w.vector("finished_list", finished);
  // In its order, so that the restarted run hands out the same slots.
  w.vector("free_list", d::list_prefix(events_.free_list, counters(d::kFree)));
  const auto used = d::slots_in_use(active, finished);
  for_each_event_field([&](const char* name, const auto& field) {
    const auto full = mirror_on_host(field);
    const auto rows = d::host_rows(full, used.size());
    for (std::size_t r = 0; r < used.size(); ++r) d::copy_slot(full, used[r], rows, static_cast<int>(r));
    w.view(name, rows);
  });
  w.value("maybe_active", maybe_active_);
  w.value("peak_held", peak_held_);
}

// Into a store of the scene's event_capacity: each saved row back into its own slot.
template <int Dim>
void AcousticEmission<Dim>::load_checkpoint(StateReader& r) {
  namespace d = detail;
  r.view_into("counters", events_.counters);
  const auto counters = mirror_on_host(events_.counters);
  const long held = counters(d::kActive) + counters(d::kFinished);
  if (counters(d::kActive) < 0 || counters(d::kFinished) < 0 || counters(d::kFree) < 0 ||
      held + counters(d::kFree) != events_.capacity)
    r.fail("acoustic_emission: its event lists do not make up event_capacity = " + std::to_string(events_.capacity) +
           " slots");
  auto read_list = [&](const char* name, const Kokkos::View<int*>& list, long n) {
    const auto slots = r.vector<int>(name);
    if (static_cast<long>(slots.size()) != n)
      r.fail(std::string("acoustic_emission/") + name + " holds " + std::to_string(slots.size()) + " slots, not " +
             std::to_string(n));
    const auto host = mirror_on_host(list);
    for (std::size_t i = 0; i < slots.size(); ++i) host(i) = slots[i];
    copy_to_device(list, host);
    return slots;
  };
  const auto active = read_list("active_list", events_.active_list, counters(d::kActive));
  const auto finished = read_list("finished_list", events_.finished_list, counters(d::kFinished));
  read_list("free_list", events_.free_list, counters(d::kFree));
  const auto used = d::slots_in_use(active, finished);
  // The writer's store had grown to this many sources per event.
  const auto saved_sources = static_cast<int>(r.shape("source").at(1));
  if (saved_sources > events_.max_sources()) grow_sources(events_, saved_sources);
  for_each_event_field([&](const char* name, const auto& field) {
    const auto full = mirror_on_host(field);
    const auto rows = d::host_rows(full, used.size());
    r.view_into(name, rows);  // refuses another shape
    for (std::size_t k = 0; k < used.size(); ++k) d::copy_slot(rows, static_cast<int>(k), full, used[k]);
    copy_to_device(field, full);
  });
  maybe_active_ = r.flag("maybe_active");
  peak_held_ = static_cast<int>(r.integer("peak_held"));
}

template <int Dim>
void AcousticEmission<Dim>::after_forces(const Particles<Dim>& p, const ContactStore<Dim>& cs,
                                         const CrackBuffer<Dim>& cb, bool new_cracks, long step, double time,
                                         double dt) {
  if (new_cracks) maybe_active_ = true;
  if (!maybe_active_) return;
  merge(p, cs, cb, new_cracks, step, dt);
  accumulate_moment_tensors<Dim>(events_, p, cs, step, time);
}

// Only a step with new cracks can add sources, so only then is the pause read back.
template <int Dim>
void AcousticEmission<Dim>::merge(const Particles<Dim>& p, const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb,
                                  bool new_cracks, long step, double dt) {
  merge_cracks_into_events<Dim>(events_, params_, p, cs, cb, step, dt);
  if (!new_cracks) return;
  for (;;) {
    copy_to_host(pause_host_, events_.merge_pause);
    const long needed = pause_host_(detail::kSourcesNeeded);
    if (needed == 0) return;
    int sources = events_.max_sources();
    while (sources < needed) sources *= 2;
    try {
      grow_sources(events_, sources);
    } catch (const std::bad_alloc& e) {  // Kokkos's RawMemoryAllocationFailure is one
      throw RuntimeError("acoustic emission: an event needs " + std::to_string(needed) +
                         " source particles, and the event store could not grow to " + std::to_string(sources) +
                         " per event for acoustic_emission.event_capacity = " + std::to_string(events_.capacity) +
                         " events (" + e.what() + "); lower event_capacity");
    }
    merge_cracks_into_events<Dim>(events_, params_, p, cs, cb, step, dt);
  }
}

template <int Dim>
void AcousticEmission<Dim>::crack_buffer_cleared() {
  Kokkos::deep_copy(Kokkos::subview(events_.counters, static_cast<int>(detail::kCrackCursor)), 0L);
}

template <int Dim>
std::vector<AeEventRecord> AcousticEmission<Dim>::drain(bool all) {
  namespace d = detail;
  auto ev = events_;
  if (all) {
    Kokkos::parallel_for("ae_finish_all", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
      for (int i = 0; i < ev.counters(d::kActive); ++i) ev.finished_list(ev.counters(d::kFinished)++) = ev.active_list(i);
      ev.counters(d::kActive) = 0;
    });
  }
  auto counters = Kokkos::create_mirror_view(events_.counters);
  copy_to_host(counters, events_.counters);
  check_overflow(counters(d::kOverflow));
  maybe_active_ = counters(d::kActive) > 0;
  // Slots are freed only here, so the count held now is the largest since the last drain.
  peak_held_ = std::max(peak_held_, static_cast<int>(counters(d::kActive) + counters(d::kFinished)));
  const int n = static_cast<int>(counters(d::kFinished));
  std::vector<AeEventRecord> out;
  if (n == 0) return out;
  Kokkos::parallel_for("ae_pack_finished", n, KOKKOS_LAMBDA(int r) {
    const int s = ev.finished_list(r);
    auto row = Kokkos::subview(ev.staging, r, Kokkos::ALL());
    row(d::kId) = static_cast<double>(ev.id(s));
    row(d::kFirstStep) = static_cast<double>(ev.first_step(s));
    row(d::kLastCrackStep) = static_cast<double>(ev.last_crack_step(s));
    row(d::kPeakStep) = static_cast<double>(ev.peak_step(s));
    row(d::kFirstTime) = ev.first_time(s);
    row(d::kPeakTime) = ev.peak_time(s);
    const double cracks = ev.tension_cracks(s) + ev.shear_cracks(s);
    for (int q = 0; q < 3; ++q) row(d::kCentre + q) = q < Dim ? ev.position_sum(s, q) / cracks : 0.0;
    for (int q = 0; q < kAeTensorSize; ++q) row(d::kTensorField + q) = ev.best_tensor(s, q);
    row(d::kM0) = ev.best_m0(s);
    row(d::kTension) = ev.tension_cracks(s);
    row(d::kShear) = ev.shear_cracks(s);
    row(d::kSources) = ev.source_count(s);
  });
  auto rows = Kokkos::subview(events_.staging, std::make_pair(0, n), Kokkos::ALL());
  auto host = Kokkos::create_mirror_view(rows);
  copy_to_host(host, rows);
  Kokkos::parallel_for("ae_free_finished", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    for (int r = 0; r < ev.counters(d::kFinished); ++r) ev.free_list(ev.counters(d::kFree)++) = ev.finished_list(r);
    ev.counters(d::kFinished) = 0;
  });
  out.resize(n);
  for (int r = 0; r < n; ++r) {
    AeEventRecord& e = out[r];
    e.id = static_cast<long>(host(r, d::kId));
    e.first_step = static_cast<long>(host(r, d::kFirstStep));
    e.last_crack_step = static_cast<long>(host(r, d::kLastCrackStep));
    e.peak_step = static_cast<long>(host(r, d::kPeakStep));
    e.first_time = host(r, d::kFirstTime);
    e.peak_time = host(r, d::kPeakTime);
    for (int q = 0; q < 3; ++q) e.centre[q] = host(r, d::kCentre + q);
    for (int q = 0; q < kAeTensorSize; ++q) e.tensor[q] = host(r, d::kTensorField + q);
    e.m0 = host(r, d::kM0);
    e.tension_cracks = static_cast<int>(host(r, d::kTension));
    e.shear_cracks = static_cast<int>(host(r, d::kShear));
    e.sources = static_cast<int>(host(r, d::kSources));
  }
  // Events close in window order, not creation order; the catalogue is in creation order.
  std::sort(out.begin(), out.end(), [](const AeEventRecord& a, const AeEventRecord& b) { return a.id < b.id; });
  return out;
}

template <int Dim>
void AcousticEmission<Dim>::check_overflow(long bits) const {
  if (bits & detail::kEventsFull)
    throw RuntimeError("acoustic emission: more than acoustic_emission.event_capacity = " +
                       std::to_string(params_.event_capacity) +
                       " events open or waiting at once; raise it (or sample more often, output.sample_interval)");
  if (bits & detail::kSourcesFull)
    throw RuntimeError("acoustic emission: internal error, a source was added to a full event (" +
                       std::to_string(events_.max_sources()) + " per event)");
  if (bits & detail::kPartnersFull)
    throw RuntimeError("acoustic emission: a source particle has more than " +
                       std::to_string(kAeMaxPartners<Dim>) + " force-carrying contacts (kAeMaxPartners)");
}

template void merge_cracks_into_events<2>(const AeEventStore<2>&, const AeParams&, const Particles<2>&,
                                          const ContactStore<2>&, const CrackBuffer<2>&, long, double);
template void merge_cracks_into_events<3>(const AeEventStore<3>&, const AeParams&, const Particles<3>&,
                                          const ContactStore<3>&, const CrackBuffer<3>&, long, double);
template void grow_sources<2>(AeEventStore<2>&, int);
template void grow_sources<3>(AeEventStore<3>&, int);
template void accumulate_moment_tensors<2>(const AeEventStore<2>&, const Particles<2>&, const ContactStore<2>&, long,
                                           double);
template void accumulate_moment_tensors<3>(const AeEventStore<3>&, const Particles<3>&, const ContactStore<3>&, long,
                                           double);
template class AcousticEmission<2>;
template class AcousticEmission<3>;

}  // namespace fjdem
