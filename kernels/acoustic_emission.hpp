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
//     window has run out. When a crack would take an event past the store's sources per event,
//     the kernel pauses at that crack; the host doubles the store's sources per event (every slot
//     keeps its rows) and launches the merge again, which goes on from the paused crack. So an
//     event is never cut at a size, and the catalogue does not depend on the initial capacity;
//   - a kernel over active events (a team each, its threads over the source particles) sums each
//     source particle's contacts in the order of its gather list into a partial tensor, then the
//     partials in source order, and keeps the tensor of the step where M0 = sqrt(sum m_j^2 / 2)
//     is largest.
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

class StateWriter;  // core/state_archive.hpp
class StateReader;

namespace detail {

// Device counters, one View so that a drain reads them in one copy.
enum AeCounter : int { kActive = 0, kFinished, kFree, kNextId, kCrackCursor, kOverflow, kCounterCount };
// Overflow bits (kSourcesFull: a bug, the merge makes room before adding sources).
enum AeOverflow : long { kEventsFull = 1, kSourcesFull = 2, kPartnersFull = 4 };
// The merge's pause (never set between steps, so never checkpointed): the sources the event
// being merged into needs (0: not paused), this step's sorted cracks merged, and their count.
enum AeMergePause : int { kSourcesNeeded = 0, kCracksMerged, kCracksSorted, kPauseCount };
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
  Kokkos::View<long*> merge_pause;  // detail::AeMergePause
  Kokkos::View<int*> active_list, finished_list, free_list;
  Kokkos::View<long*> id, first_step, last_crack_step, peak_step;
  Kokkos::View<double*> first_time, peak_time;
  Kokkos::View<int*> window_steps;           // steps the event stays open after its last crack
  Kokkos::View<double* [Dim]> position_sum;  // sum of crack positions, m
  Kokkos::View<int*> tension_cracks, shear_cracks, source_count;
  Kokkos::View<int**> source;                // slot x max_sources: particle index
  Kokkos::View<int**> partner_count;         // slot x max_sources
  Kokkos::View<int**> partner;               // slot x (source * kPartners + j): particle index
  Kokkos::View<double** [Dim]> reference_force;  // same index: F0, N
  Kokkos::View<double***> partial;           // slot x source x kAeTensorSize, this step
  Kokkos::View<double**> best_tensor;        // slot x kAeTensorSize, at the peak M0
  Kokkos::View<double*> best_m0;
  Kokkos::View<int*> crack_order;            // this step's crack slots, sorted
  Kokkos::View<double**> staging;            // finished events, detail::AeField per row
  int capacity = 0;
  // Source particles per event slot (grow_sources doubles it).
  KOKKOS_INLINE_FUNCTION int max_sources() const { return static_cast<int>(source.extent(1)); }

  AeEventStore() = default;
  AeEventStore(int events, int sources, int crack_capacity)
      : counters("ae_counters", detail::kCounterCount), merge_pause("ae_merge_pause", detail::kPauseCount),
        active_list("ae_active_list", events), finished_list("ae_finished_list", events),
        free_list("ae_free_list", events),
        id("ae_id", events), first_step("ae_first_step", events), last_crack_step("ae_last_crack_step", events),
        peak_step("ae_peak_step", events), first_time("ae_first_time", events), peak_time("ae_peak_time", events),
        window_steps("ae_window_steps", events), position_sum("ae_position_sum", events),
        tension_cracks("ae_tension_cracks", events), shear_cracks("ae_shear_cracks", events),
        source_count("ae_source_count", events), source("ae_source", events, sources),
        partner_count("ae_partner_count", events, sources), partner("ae_partner", events, sources * kPartners),
        reference_force("ae_reference_force", events, sources * kPartners),
        partial("ae_partial", events, sources, kAeTensorSize),
        best_tensor("ae_best_tensor", events, kAeTensorSize), best_m0("ae_best_m0", events),
        crack_order("ae_crack_order", crack_capacity), staging("ae_staging", events, detail::kFieldCount),
        capacity(events) {}
};

// The store with `sources` source particles per slot (more than it has), every slot's rows kept.
template <int Dim>
void grow_sources(AeEventStore<Dim>& ev, int sources);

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
  if (n == ev.max_sources()) {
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
                              const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb, long step, double dt);

// The moment tensor of every active event at this step; keeps the one of largest M0.
template <int Dim>
void accumulate_moment_tensors(const AeEventStore<Dim>& ev, const Particles<Dim>& p, const ContactStore<Dim>& cs,
                               long step, double time);

extern template void merge_cracks_into_events<2>(const AeEventStore<2>&, const AeParams&, const Particles<2>&,
                                                 const ContactStore<2>&, const CrackBuffer<2>&, long, double);
extern template void merge_cracks_into_events<3>(const AeEventStore<3>&, const AeParams&, const Particles<3>&,
                                                 const ContactStore<3>&, const CrackBuffer<3>&, long, double);
extern template void accumulate_moment_tensors<2>(const AeEventStore<2>&, const Particles<2>&, const ContactStore<2>&,
                                                  long, double);
extern template void accumulate_moment_tensors<3>(const AeEventStore<3>&, const Particles<3>&, const ContactStore<3>&,
                                                  long, double);

// The acoustic-emission instrument of one simulation: exists only when the scene asks for it.
template <int Dim>
class AcousticEmission {
 public:
  AcousticEmission(const AeParams& params, int crack_capacity);

  const AeParams& params() const { return params_; }
  // The most event slots in use at once so far (open and waiting), for sizing event_capacity.
  int peak_held() const { return peak_held_; }

  // Checkpoints (core/state_archive.hpp): the counters, the three slot lists and one row per slot
  // in use (open events, and closed ones not yet drained), so that open events go on after a
  // restart and the file grows with the events held, not with event_capacity. Only declared
  // here, so that this header needs no checkpoint code.
  void save_checkpoint(StateWriter& w) const;
  void load_checkpoint(StateReader& r);

  // After each force evaluation. `new_cracks`: the evaluation(s) since the last call broke
  // elements. Without cracks and with no event open, nothing is launched.
  void after_forces(const Particles<Dim>& p, const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb, bool new_cracks,
                    long step, double time, double dt);

  // The crack buffer was emptied (Simulation::drain_cracks): read it again from its start.
  void crack_buffer_cleared();

  // Finished events, in creation order; with `all`, the open ones too (end of run). Frees their slots.
  std::vector<AeEventRecord> drain(bool all);

 private:
  void check_overflow(long bits) const;
  // Runs the merge, growing the store's sources per event while an event needs more.
  void merge(const Particles<Dim>& p, const ContactStore<Dim>& cs, const CrackBuffer<Dim>& cb, bool new_cracks,
             long step, double dt);

  // Calls visit(name, field) for every per-slot array that a checkpoint saves the rows in use of.
  template <class Visit>
  void for_each_event_field(Visit&& visit) const;

  AeParams params_;
  AeEventStore<Dim> events_;
  Kokkos::View<long*, Kokkos::HostSpace> pause_host_;  // merge_pause, read back after a merge with new cracks
  bool maybe_active_ = false;  // an event may be open: launch the kernels
  int peak_held_ = 0;
};

extern template class AcousticEmission<2>;
extern template class AcousticEmission<3>;

}  // namespace fjdem
