// Acoustic emission from micro-cracks (spec: acoustic-emission.md), after Hazzard and Young: the
// moment tensor of an event is the change of the contact forces around its cracks,
//     M_ij = sum_c dF_c,i R_c,j ,  dF_c = F_c - F0_c ,  R_c = (contact point) - (event centre),
// over every contact c of every source particle, F_c being the force the source particle exerts
// on its partner (opening cracks push on their neighbours: positive trace). Symmetric part only.
//
// Device side, in fixed-capacity arrays (one View per field, one slot per event):
//   - each step, a one-thread kernel merges the step's new cracks (from the flat-joint crack
//     buffer, sorted by first, second, element so that the merge is the same on every backend)
//     into events, records the reference forces of new source particles, and closes events whose
//     window has run out;
//   - a kernel over (active event x source particle) sums the source particle's contacts in the
//     order of its gather list into a partial tensor; a kernel over active events sums the partials
//     in source order and keeps the tensor of the step where M0 = sqrt(sum m_j^2 / 2) is largest.
//     Fixed order throughout, no floating-point atomics: Serial, OpenMP and CUDA give one catalogue.
//   - finished events are packed into a staging array and copied to the host in one deep_copy
//     per drain (core/ calls drain() at its sampling interval).
// Reference forces: F0 is stored per (event, source particle) for each contact that carries a
// force when the particle joins, as (partner particle, force). A contact that carries no force
// then, or forms later, counts with F0 = 0; a stored contact that has left the neighbour list
// counts with F = 0 (dF = -F0) at the contact point of the two particles' current positions.
// Wall contacts are not counted (the store holds particle pairs only).
#pragma once
#include <Kokkos_Core.hpp>
#include <algorithm>
#include <string>
#include <vector>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/errors.hpp"
#include "core/ae_record.hpp"
#include "core/particles.hpp"
#include "kernels/flat_joint.hpp"

namespace fjdem {

namespace detail {

// Device counters, one View so that a drain reads them in one copy.
enum AeCounter : int { kActive = 0, kFinished, kFree, kNextId, kCrackCursor, kOverflow, kCounterCount };
// Overflow bits.
enum AeOverflow : long { kEventsFull = 1, kSourcesFull = 2, kPartnersFull = 4 };
// Fields of the staging array, one row per finished event.
enum AeField : int {
  kId = 0, kFirstStep, kLastCrackStep, kPeakStep, kFirstTime, kPeakTime, kCentre,
  kTensorField = kCentre + 3, kM0 = kTensorField + kAeTensorSize, kTension, kShear, kSources, kFieldCount
};

// The contact point of two spheres: the middle of their gap on the line of centres (as
// pair_geometry), computed from the lower index so that both sides of a contact agree exactly.
template <int Dim>
KOKKOS_INLINE_FUNCTION Vec<Dim> contact_point(const Vec<Dim>& xa, double ra, const Vec<Dim>& xb, double rb) {
  const Vec<Dim> d = xb - xa;
  const double dist = norm(d);
  return xa + ((ra + 0.5 * (dist - ra - rb)) / dist) * d;
}

}  // namespace detail

// Symmetric part of dF (x) R, added to m (kAeTensorSize components).
template <int Dim>
KOKKOS_INLINE_FUNCTION void add_force_dipole(const Vec<Dim>& df, const Vec<Dim>& r, double* m) {
  m[kMxx] += df[0] * r[0];
  m[kMyy] += df[1] * r[1];
  m[kMxy] += 0.5 * (df[0] * r[1] + df[1] * r[0]);
  if constexpr (Dim == 3) {
    m[kMzz] += df[2] * r[2];
    m[kMxz] += 0.5 * (df[0] * r[2] + df[2] * r[0]);
    m[kMyz] += 0.5 * (df[1] * r[2] + df[2] * r[1]);
  }
}

// M0 = sqrt(sum of squared eigenvalues / 2) = Frobenius norm / sqrt 2: no eigen-solve needed.
KOKKOS_INLINE_FUNCTION double scalar_moment_of(const double* m) {
  const double diagonal = m[kMxx] * m[kMxx] + m[kMyy] * m[kMyy] + m[kMzz] * m[kMzz];
  const double off = m[kMxy] * m[kMxy] + m[kMxz] * m[kMxz] + m[kMyz] * m[kMyz];
  return compat::sqrt(0.5 * (diagonal + 2.0 * off));
}

// The event arrays on the device. Slot s is free, active (in active_list) or finished (in
// finished_list, waiting for the host).
template <int Dim>
struct AeEventStore {
  static constexpr int kPartners = kAeMaxPartners<Dim>;
  Kokkos::View<long*> counters;  // detail::AeCounter
  Kokkos::View<int*> active_list, finished_list, free_list;
  Kokkos::View<long*> id, first_step, last_crack_step, peak_step;
  Kokkos::View<double*> first_time, peak_time;
  Kokkos::View<int*> window_steps;           // steps the event stays open after its last crack
  Kokkos::View<double* [Dim]> position_sum;  // sum of crack positions, m
  Kokkos::View<int*> tension_cracks, shear_cracks, source_count;
  Kokkos::View<int**> source;                // slot x kAeMaxSources: particle index
  Kokkos::View<int**> partner_count;         // slot x kAeMaxSources
  Kokkos::View<int**> partner;               // slot x (source * kPartners + j): particle index
  Kokkos::View<double** [Dim]> reference_force;  // same index: F0, N
  Kokkos::View<double***> partial;           // slot x source x kAeTensorSize, this step
  Kokkos::View<double**> best_tensor;        // slot x kAeTensorSize, at the peak M0
  Kokkos::View<double*> best_m0;
  Kokkos::View<int*> crack_order;            // this step's crack slots, sorted
  Kokkos::View<double**> staging;            // finished events, detail::AeField per row
  int capacity = 0;

  AeEventStore() = default;
  AeEventStore(int events, int crack_capacity)
      : counters("ae_counters", detail::kCounterCount),
        active_list("ae_active_list", events), finished_list("ae_finished_list", events),
        free_list("ae_free_list", events),
        id("ae_id", events), first_step("ae_first_step", events), last_crack_step("ae_last_crack_step", events),
        peak_step("ae_peak_step", events), first_time("ae_first_time", events), peak_time("ae_peak_time", events),
        window_steps("ae_window_steps", events), position_sum("ae_position_sum", events),
        tension_cracks("ae_tension_cracks", events), shear_cracks("ae_shear_cracks", events),
        source_count("ae_source_count", events), source("ae_source", events, kAeMaxSources),
        partner_count("ae_partner_count", events, kAeMaxSources),
        partner("ae_partner", events, kAeMaxSources * kPartners),
        reference_force("ae_reference_force", events, kAeMaxSources * kPartners),
        partial("ae_partial", events, kAeMaxSources, kAeTensorSize),
        best_tensor("ae_best_tensor", events, kAeTensorSize), best_m0("ae_best_m0", events),
        crack_order("ae_crack_order", crack_capacity), staging("ae_staging", events, detail::kFieldCount),
        capacity(events) {}
};

// Records F0 of every force-carrying contact of particle p, as source k of event slot s.
template <int Dim>
KOKKOS_INLINE_FUNCTION void record_reference_forces(const AeEventStore<Dim>& ev, const ContactStore<Dim>& cs, int s,
                                                    int k, int p) {
  constexpr int kPartners = kAeMaxPartners<Dim>;
  int count = 0;
  for (int e = cs.particle_start(p); e < cs.particle_start(p + 1); ++e) {
    const int c = cs.particle_entries(e) >> 1;
    const bool is_second = cs.particle_entries(e) & 1;
    Vec<Dim> f = load<Dim>(cs.force_on_second, c);
    if (is_second) f = -f;  // the force p exerts on its partner
    bool carries = false;
    for (int d = 0; d < Dim; ++d) carries |= f[d] != 0.0;
    if (!carries) continue;
    if (count == kPartners) {
      ev.counters(detail::kOverflow) |= detail::kPartnersFull;
      break;
    }
    const int slot = k * kPartners + count;
    ev.partner(s, slot) = is_second ? cs.first(c) : cs.second(c);
    for (int d = 0; d < Dim; ++d) ev.reference_force(s, slot, d) = f[d];
    ++count;
  }
  ev.partner_count(s, k) = count;
}

// Makes particle p a source of event slot s (no-op when it already is).
template <int Dim>
KOKKOS_INLINE_FUNCTION void add_source(const AeEventStore<Dim>& ev, const ContactStore<Dim>& cs, int s, int p) {
  const int n = ev.source_count(s);
  for (int k = 0; k < n; ++k)
    if (ev.source(s, k) == p) return;
  if (n == kAeMaxSources) {
    ev.counters(detail::kOverflow) |= detail::kSourcesFull;
    return;
  }
  ev.source(s, n) = p;
  ev.source_count(s) = n + 1;
  record_reference_forces<Dim>(ev, cs, s, n, p);
}

// How many of particles a and b are not yet sources of event slot s.
template <int Dim>
KOKKOS_INLINE_FUNCTION int new_sources(const AeEventStore<Dim>& ev, int s, int a, int b) {
  bool has_a = false, has_b = false;
  for (int k = 0; k < ev.source_count(s); ++k) {
    has_a |= ev.source(s, k) == a;
    has_b |= ev.source(s, k) == b;
  }
  return (has_a ? 0 : 1) + (has_b ? 0 : 1);
}

// Orders crack slots by (step, first, second, element): insertion sort, few cracks per step.
template <int Dim>
KOKKOS_INLINE_FUNCTION bool crack_before(const CrackBuffer<Dim>& cb, int a, int b) {
  if (cb.step(a) != cb.step(b)) return cb.step(a) < cb.step(b);
  for (int k = 0; k < 3; ++k)
    if (cb.where(a, k) != cb.where(b, k)) return cb.where(a, k) < cb.where(b, k);
  return false;
}

// One step of event bookkeeping (one thread): close events whose window has run out, then merge
// the cracks recorded since the last call. `step` is the step just computed.
template <int Dim>
void merge_cracks_into_events(const AeEventStore<Dim>& ev, const AeParams& params, const Particles<Dim>& p,
                              const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb, long step, double dt) {
  namespace d = detail;
  auto radius = p.radius;
  const int crack_capacity = cb.capacity;
  Kokkos::parallel_for("ae_merge_cracks", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    auto& counter = ev.counters;
    if (counter(d::kOverflow) != 0) return;  // the host stops the run at its next drain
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
    const int n = recorded - from;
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

    for (int k = 0; k < n; ++k) {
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
      // A full event (its source particles would pass kAeMaxSources) closes here; the crack
      // starts a new event at the same place.
      if (target >= 0 && ev.source_count(target) + new_sources<Dim>(ev, target, a, b) > kAeMaxSources) {
        int kept_open = 0;
        for (int i = 0; i < counter(d::kActive); ++i)
          if (ev.active_list(i) != target) ev.active_list(kept_open++) = ev.active_list(i);
        counter(d::kActive) = kept_open;
        ev.finished_list(counter(d::kFinished)++) = target;
        target = -1;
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

// The moment tensor of every active event at this step; keeps the one of largest M0.
template <int Dim>
void accumulate_moment_tensors(const AeEventStore<Dim>& ev, const Particles<Dim>& p, const ContactStore<Dim>& cs,
                               long step, double time) {
  namespace d = detail;
  constexpr int kPartners = kAeMaxPartners<Dim>;
  auto x = p.x;
  auto radius = p.radius;
  Kokkos::parallel_for("ae_source_tensors", ev.capacity * kAeMaxSources, KOKKOS_LAMBDA(int item) {
    const int i = item / kAeMaxSources, k = item % kAeMaxSources;
    if (i >= ev.counters(d::kActive)) return;
    const int s = ev.active_list(i);
    if (k >= ev.source_count(s)) return;
    const int src = ev.source(s, k);
    const double cracks = ev.tension_cracks(s) + ev.shear_cracks(s);
    Vec<Dim> centre;
    for (int q = 0; q < Dim; ++q) centre[q] = ev.position_sum(s, q) / cracks;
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
  Kokkos::parallel_for("ae_event_tensors", ev.capacity, KOKKOS_LAMBDA(int i) {
    if (i >= ev.counters(d::kActive)) return;
    const int s = ev.active_list(i);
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
}

// Free slots popped from the end: slot 0 first. A free function because nvcc refuses device
// lambdas inside constructors.
template <class Events>
void init_free_slots(const Events& ev, int capacity) {
  Kokkos::parallel_for("ae_init", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
    for (int s = 0; s < capacity; ++s) ev.free_list(s) = capacity - 1 - s;
    ev.counters(detail::kFree) = capacity;
  });
}

// The acoustic-emission instrument of one simulation: exists only when the scene asks for it.
template <int Dim>
class AcousticEmission {
 public:
  AcousticEmission(const AeParams& params, int crack_capacity)
      : params_(params), events_(params.event_capacity, crack_capacity) {
    init_free_slots(events_, params.event_capacity);
  }

  const AeParams& params() const { return params_; }
  // The most event slots in use at once so far (open and waiting), for sizing event_capacity.
  int peak_held() const { return peak_held_; }

  // Checkpoints (core/checkpoint.hpp): every device array of the events, so that open events go
  // on after a restart. Templates, so that this header needs no checkpoint code.
  template <class Writer>
  void save_checkpoint(Writer& w) const {
    for_each_view([&](const char* name, const auto& view) { w.view(name, view); });
    w.value("maybe_active", maybe_active_);
    w.value("peak_held", peak_held_);
  }
  template <class Reader>
  void load_checkpoint(Reader& r) {
    for_each_view([&](const char* name, const auto& view) { r.view_into(name, view); });
    maybe_active_ = r.flag("maybe_active");
    peak_held_ = static_cast<int>(r.integer("peak_held"));
  }

  // After each force evaluation. `new_cracks`: the evaluation(s) since the last call broke
  // elements. Without cracks and with no event open, nothing is launched.
  void after_forces(const Particles<Dim>& p, const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb, bool new_cracks,
                    long step, double time, double dt) {
    if (new_cracks) maybe_active_ = true;
    if (!maybe_active_) return;
    merge_cracks_into_events<Dim>(events_, params_, p, cs, cb, step, dt);
    accumulate_moment_tensors<Dim>(events_, p, cs, step, time);
  }

  // The crack buffer was emptied (Simulation::drain_cracks): read it again from its start.
  void crack_buffer_cleared() {
    Kokkos::deep_copy(Kokkos::subview(events_.counters, static_cast<int>(detail::kCrackCursor)), 0L);
  }

  // Finished events, in creation order; with `all`, the open ones too (end of run). Frees their slots.
  std::vector<AeEventRecord> drain(bool all) {
    namespace d = detail;
    auto ev = events_;
    if (all) {
      Kokkos::parallel_for("ae_finish_all", Kokkos::RangePolicy<>(0, 1), KOKKOS_LAMBDA(int) {
        for (int i = 0; i < ev.counters(d::kActive); ++i) ev.finished_list(ev.counters(d::kFinished)++) = ev.active_list(i);
        ev.counters(d::kActive) = 0;
      });
    }
    auto counters = Kokkos::create_mirror_view(events_.counters);
    Kokkos::deep_copy(counters, events_.counters);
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
    Kokkos::deep_copy(host, rows);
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

 private:
  void check_overflow(long bits) const {
    if (bits & detail::kEventsFull)
      throw RuntimeError("acoustic emission: more than acoustic_emission.event_capacity = " +
                         std::to_string(params_.event_capacity) +
                         " events open or waiting at once; raise it (or sample more often, output.sample_interval)");
    if (bits & detail::kSourcesFull)
      throw RuntimeError("acoustic emission: internal error, an event gathered more than " +
                         std::to_string(kAeMaxSources) + " source particles (kAeMaxSources)");
    if (bits & detail::kPartnersFull)
      throw RuntimeError("acoustic emission: a source particle has more than " +
                         std::to_string(kAeMaxPartners<Dim>) + " force-carrying contacts (kAeMaxPartners)");
  }

  template <class Visit>
  void for_each_view(Visit&& visit) const {
    const auto& e = events_;
    visit("counters", e.counters);
    visit("active_list", e.active_list);
    visit("finished_list", e.finished_list);
    visit("free_list", e.free_list);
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

  AeParams params_;
  AeEventStore<Dim> events_;
  bool maybe_active_ = false;  // an event may be open: launch the kernels
  int peak_held_ = 0;
};

}  // namespace fjdem
