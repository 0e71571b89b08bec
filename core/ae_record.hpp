// The plain types acoustic emission hands between the device (kernels/acoustic_emission.hpp) and
// the host catalogue (analysis/ae_catalogue.hpp): no Kokkos here.
#pragma once

namespace fjdem {

// Source particles per event: the store starts with room for kAeInitialSources per event and
// doubles it whenever an event needs more, so no event is ever cut at a size. Force-carrying
// contacts per source particle with a stored F0 are bounded (touching disks rarely exceed 8,
// spheres 16).
constexpr int kAeInitialSources = 32;
// Until 2026-12 the store had a fixed 32 sources per event and split larger events; the
// catalogue statistics still count the events beyond it (analysis/bvalue.hpp).
constexpr int kAeFormerSourceLimit = 32;
template <int Dim>
constexpr int kAeMaxPartners = Dim == 2 ? 16 : 32;

// Symmetric tensor components, in this order (2D: zz, xz, yz stay 0).
enum AeTensor : int { kMxx = 0, kMyy, kMzz, kMxy, kMxz, kMyz, kAeTensorSize };

struct AeParams {
  double merge_radius_factor = 6.0;  // r_merge = factor x the larger radius of the crack's particles
  int duration_steps = 40;           // window D after an event's last crack (duration = steps)
  double s_wave_speed = 0.0;         // m/s; > 0: window = r_merge / v_s in steps (duration = s_wave)
  int event_capacity = 1024;         // events held on the device at once (active + not yet drained)
  int initial_sources = kAeInitialSources;  // source particles per event the store starts with (grows on demand)
};

// One finished event as the device hands it over. Tensor in N m (2D: N m per metre of thickness).
struct AeEventRecord {
  long id = 0;  // creation order, from 0
  long first_step = 0, last_crack_step = 0, peak_step = 0;
  double first_time = 0, peak_time = 0;
  double centre[3] = {0, 0, 0};  // mean position of the cracks, m
  double tensor[kAeTensorSize] = {0, 0, 0, 0, 0, 0};
  double m0 = 0;  // sqrt(sum m_j^2 / 2) of that tensor
  int tension_cracks = 0, shear_cracks = 0, sources = 0;
};

}  // namespace fjdem
