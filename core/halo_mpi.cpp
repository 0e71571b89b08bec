#include "core/halo_mpi.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <type_traits>

#include "core/transfer.hpp"

#if defined(KOKKOS_ENABLE_CUDA)
#include <cuda_runtime_api.h>
#elif defined(KOKKOS_ENABLE_HIP)
#include <hip/hip_runtime_api.h>
#endif

namespace fjdem {

namespace {

std::vector<int> offsets_of(const std::vector<int>& counts) {
  std::vector<int> offsets(counts.size(), 0);
  for (std::size_t k = 1; k < counts.size(); ++k) offsets[k] = offsets[k - 1] + counts[k - 1];
  return offsets;
}

// Which of the `candidates` (Dim coordinates each) lie within `width` of one of the `points`:
// a grid of cells that wide over the points, each candidate tested against the 3^Dim cells about it.
template <int Dim>
std::vector<char> within(const std::vector<double>& points, const std::vector<double>& candidates, double width) {
  const std::size_t n = points.size() / Dim, m = candidates.size() / Dim;
  std::vector<char> near(m, 0);
  if (n == 0 || m == 0) return near;
  double lo[Dim], hi[Dim];
  for (int k = 0; k < Dim; ++k) {
    lo[k] = hi[k] = points[k];
    for (std::size_t i = 1; i < n; ++i) {
      lo[k] = std::min(lo[k], points[i * Dim + k]);
      hi[k] = std::max(hi[k], points[i * Dim + k]);
    }
  }
  int cells[Dim];
  long cell_count = 1;
  for (int k = 0; k < Dim; ++k) {
    cells[k] = std::max(1, std::min(1 << 20, static_cast<int>((hi[k] - lo[k]) / width)));
    cell_count *= cells[k];
  }
  auto cell_of = [&](const double* x, int k) {
    return std::max(0, std::min(cells[k] - 1, static_cast<int>(std::floor((x[k] - lo[k]) / width))));
  };
  auto flat = [&](const int* c) {
    long f = 0;
    for (int k = Dim - 1; k >= 0; --k) f = f * cells[k] + c[k];
    return f;
  };
  std::vector<int> start(cell_count + 1, 0), in_cell(n);
  auto cell_index = [&](const double* x) {
    int c[Dim];
    for (int k = 0; k < Dim; ++k) c[k] = cell_of(x, k);
    return flat(c);
  };
  for (std::size_t i = 0; i < n; ++i) ++start[cell_index(&points[i * Dim]) + 1];
  for (long c = 0; c < cell_count; ++c) start[c + 1] += start[c];
  std::vector<int> fill(start.begin(), start.end() - 1);
  for (std::size_t i = 0; i < n; ++i) in_cell[fill[cell_index(&points[i * Dim])]++] = static_cast<int>(i);
  for (std::size_t j = 0; j < m; ++j) {
    const double* y = &candidates[j * Dim];
    // Cells beyond the grid's edge are clamped to it, so a candidate outside the points' box
    // still meets the points of the edge cells (the distance test decides).
    int c[Dim], d[Dim];
    for (int k = 0; k < Dim; ++k) {
      c[k] = cell_of(y, k);
      d[k] = -1;
    }
    while (!near[j]) {
      int nc[Dim];
      bool inside = true;
      for (int k = 0; k < Dim; ++k) {
        nc[k] = c[k] + d[k];
        inside = inside && nc[k] >= 0 && nc[k] < cells[k];
      }
      if (inside) {
        const long f = flat(nc);
        for (int s = start[f]; s < start[f + 1] && !near[j]; ++s) {
          double r2 = 0;
          for (int k = 0; k < Dim; ++k) r2 += (points[in_cell[s] * Dim + k] - y[k]) * (points[in_cell[s] * Dim + k] - y[k]);
          near[j] = r2 < width * width;
        }
      }
      int k = 0;
      while (k < Dim && d[k] == 1) d[k++] = -1;
      if (k == Dim) break;
      ++d[k];
    }
  }
  return near;
}

// Every field of p, one after another, as doubles (exact for the int field too), and back: the
// whole state of the particles a regather offers. Both ends are the same build, so the same layout.
template <int Dim>
void append_fields(const Particles<Dim>& p, std::vector<double>& out) {
  Particles<Dim>::visit_fields(p, [&out](const char*, const auto& view) {
    const auto h = mirror_on_host(view);
    for (std::size_t k = 0; k < h.span(); ++k) out.push_back(static_cast<double>(h.data()[k]));
  });
}

template <int Dim>
void read_fields(Particles<Dim>& p, const double* in) {
  Particles<Dim>::visit_fields(p, [&in](const char*, auto& view) {
    auto h = Kokkos::create_mirror_view(view);
    using Value = typename std::decay_t<decltype(h)>::value_type;
    for (std::size_t k = 0; k < h.span(); ++k) h.data()[k] = static_cast<Value>(*in++);
    copy_to_device(view, h);
  });
}

}  // namespace

template <int Dim>
MpiHalo<Dim>::MpiHalo(MPI_Comm comm, const Particles<Dim>& all, double reach, double margin)
    : comm_(comm), width_(reach + margin) {
  partition(all.count);
  const int first = starts_[rank_], end = starts_[rank_ + 1];
  const auto x = mirror_on_host(all.x);
  std::vector<double> owned_x, all_x;
  for (int i = 0; i < all.count; ++i)
    for (int k = 0; k < Dim; ++k) {
      all_x.push_back(x(i, k));
      if (i >= first && i < end) owned_x.push_back(x(i, k));
    }
  const std::vector<char> near = within<Dim>(owned_x, all_x, width_);
  std::vector<int> ids;
  for (int j = 0; j < all.count; ++j)
    if ((j >= first && j < end) || near[j]) ids.push_back(j);
  take_rows(all, ids);
}

template <int Dim>
MpiHalo<Dim>::MpiHalo(MPI_Comm comm, const Particles<Dim>& all, double reach, double margin,
                      const std::vector<int>& ids)
    : comm_(comm), width_(reach + margin) {
  partition(all.count);
  take_rows(all, ids);
}

template <int Dim>
void MpiHalo<Dim>::partition(int particles) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &ranks_);
  total_ = particles;
  starts_.resize(ranks_ + 1);
  for (int r = 0; r <= ranks_; ++r) starts_[r] = static_cast<int>(static_cast<long>(particles) * r / ranks_);
  owned_ = starts_[rank_ + 1] - starts_[rank_];
}

template <int Dim>
void MpiHalo<Dim>::take_rows(const Particles<Dim>& all, const std::vector<int>& ids) {
  local_ = Particles<Dim>(static_cast<int>(ids.size()));
  copy_particle_rows(all, ids, local_, first_rows(ids.size()));
  adopt(ids);
}

template <int Dim>
void MpiHalo<Dim>::adopt(const std::vector<int>& ids) {
  ids_ = ids;
  const int first = starts_[rank_], end = starts_[rank_ + 1];
  owned_rows_.clear();
  global_id_ = Kokkos::View<int*>("global_id", ids.size());
  ghost_ = Kokkos::View<unsigned char*>("ghost", ids.size());
  auto id = Kokkos::create_mirror_view(global_id_);
  auto ghost = Kokkos::create_mirror_view(ghost_);
  for (std::size_t r = 0; r < ids.size(); ++r) {
    id(r) = ids[r];
    ghost(r) = ids[r] < first || ids[r] >= end;
    if (!ghost(r)) owned_rows_.push_back(static_cast<int>(r));
  }
  copy_to_device(global_id_, id);
  copy_to_device(ghost_, ghost);
  most_ghosts_ = std::max(most_ghosts_, ghost_count());

  // The exchange plan. Ghosts in ascending id come grouped by owner, in rank order; each owner
  // learns which of its particles a rank wants from the ids it is sent.
  std::vector<int> request_counts(ranks_, 0), requested;
  receive_index_.clear();
  send_index_.clear();
  for (std::size_t r = 0; r < ids.size(); ++r) {
    if (!ghost(r)) continue;
    const int owner = static_cast<int>(std::upper_bound(starts_.begin(), starts_.end(), ids[r]) - starts_.begin()) - 1;
    ++request_counts[owner];
    requested.push_back(ids[r]);
    receive_index_.push_back(static_cast<int>(r));
  }
  std::vector<int> wanted_counts(ranks_, 0);
  MPI_Alltoall(request_counts.data(), 1, MPI_INT, wanted_counts.data(), 1, MPI_INT, comm_);
  const std::vector<int> request_offsets = offsets_of(request_counts), wanted_offsets = offsets_of(wanted_counts);
  std::vector<int> wanted(wanted_offsets.back() + wanted_counts.back());
  MPI_Alltoallv(requested.data(), request_counts.data(), request_offsets.data(), MPI_INT, wanted.data(),
                wanted_counts.data(), wanted_offsets.data(), MPI_INT, comm_);
  for (int w : wanted) send_index_.push_back(static_cast<int>(std::lower_bound(ids.begin(), ids.end(), w) - ids.begin()));
  send_counts_.assign(ranks_, 0);
  receive_counts_.assign(ranks_, 0);
  for (int r = 0; r < ranks_; ++r) {
    send_counts_[r] = wanted_counts[r] * kStateDoubles;
    receive_counts_[r] = request_counts[r] * kStateDoubles;
  }
  send_offsets_ = offsets_of(send_counts_);
  receive_offsets_ = offsets_of(receive_counts_);
  send_buffer_.resize(send_index_.size() * kStateDoubles);
  receive_buffer_.resize(receive_index_.size() * kStateDoubles);
}

template <int Dim>
void MpiHalo<Dim>::exchange(Particles<Dim>& p) {
  const double start = MPI_Wtime();
  constexpr int spin = kSpinDim<Dim>;
  auto x = mirror_on_host(p.x);
  auto v = mirror_on_host(p.v);
  auto omega = mirror_on_host(p.omega);
  double* out = send_buffer_.data();
  for (int i : send_index_) {
    for (int k = 0; k < Dim; ++k) *out++ = x(i, k);
    for (int k = 0; k < Dim; ++k) *out++ = v(i, k);
    for (int k = 0; k < spin; ++k) *out++ = omega(i, k);
  }
  MPI_Alltoallv(send_buffer_.data(), send_counts_.data(), send_offsets_.data(), MPI_DOUBLE, receive_buffer_.data(),
                receive_counts_.data(), receive_offsets_.data(), MPI_DOUBLE, comm_);
  const double* in = receive_buffer_.data();
  for (int i : receive_index_) {
    for (int k = 0; k < Dim; ++k) x(i, k) = *in++;
    for (int k = 0; k < Dim; ++k) v(i, k) = *in++;
    for (int k = 0; k < spin; ++k) omega(i, k) = *in++;
  }
  copy_to_device(p.x, x);
  copy_to_device(p.v, v);
  copy_to_device(p.omega, omega);
  communication_seconds_ += MPI_Wtime() - start;
}

template <int Dim>
typename HaloHook<Dim>::Regathered MpiHalo<Dim>::choose_ghosts(const Particles<Dim>& p) {
  const double start = MPI_Wtime();
  const auto x = mirror_on_host(p.x);

  // Every rank's box about its owned particles; each sends a rank the owned particles within the
  // ghost width of that box (a superset of the ghosts it needs), which it then filters.
  std::vector<double> owned_x;
  double box[2 * Dim];
  for (int k = 0; k < Dim; ++k) {
    box[k] = 1e300;
    box[Dim + k] = -1e300;
  }
  for (int i : owned_rows_)
    for (int k = 0; k < Dim; ++k) {
      owned_x.push_back(x(i, k));
      box[k] = std::min(box[k], x(i, k));
      box[Dim + k] = std::max(box[Dim + k], x(i, k));
    }
  std::vector<double> boxes(2 * Dim * ranks_);
  MPI_Allgather(box, 2 * Dim, MPI_DOUBLE, boxes.data(), 2 * Dim, MPI_DOUBLE, comm_);
  // To each rank: how many, their global ids, then their whole state (append_fields).
  std::vector<double> send;
  std::vector<int> send_counts(ranks_, 0), receive_counts(ranks_);
  for (int s = 0; s < ranks_; ++s) {
    if (s == rank_) continue;
    const double* b = &boxes[2 * Dim * s];
    std::vector<int> rows;
    for (int i : owned_rows_) {
      double d2 = 0;
      for (int k = 0; k < Dim; ++k) {
        const double gap = std::max({b[k] - x(i, k), x(i, k) - b[Dim + k], 0.0});
        d2 += gap * gap;
      }
      if (d2 < width_ * width_) rows.push_back(i);
    }
    const std::size_t begin = send.size();
    send.push_back(static_cast<double>(rows.size()));
    for (int i : rows) send.push_back(ids_[i]);
    Particles<Dim> offer(static_cast<int>(rows.size()));
    copy_particle_rows(p, rows, offer, first_rows(rows.size()));
    append_fields(offer, send);
    send_counts[s] = static_cast<int>(send.size() - begin);
  }
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, receive_counts.data(), 1, MPI_INT, comm_);
  const std::vector<int> send_offsets = offsets_of(send_counts), receive_offsets = offsets_of(receive_counts);
  std::vector<double> received(receive_offsets.back() + receive_counts.back());
  MPI_Alltoallv(send.data(), send_counts.data(), send_offsets.data(), MPI_DOUBLE, received.data(),
                receive_counts.data(), receive_offsets.data(), MPI_DOUBLE, comm_);

  // The offers, rank after rank, each in ascending id: ascending overall.
  std::vector<Particles<Dim>> offers(ranks_);
  std::vector<int> offer_id, offer_rank, offer_row;
  std::vector<double> offered_x;
  for (int s = 0; s < ranks_; ++s) {
    if (receive_counts[s] == 0) continue;
    const double* in = &received[receive_offsets[s]];
    const int n = static_cast<int>(*in++);
    for (int c = 0; c < n; ++c) {
      offer_id.push_back(static_cast<int>(*in++));
      offer_rank.push_back(s);
      offer_row.push_back(c);
    }
    offers[s] = Particles<Dim>(n);
    read_fields(offers[s], in);
    const auto ox = mirror_on_host(offers[s].x);
    for (int c = 0; c < n; ++c)
      for (int k = 0; k < Dim; ++k) offered_x.push_back(ox(c, k));
  }
  const std::vector<char> near = within<Dim>(owned_x, offered_x, width_);

  // The new local set: the owned particles and the near offers, merged by global id; each new
  // row comes from an old local row (owned) or an offer's.
  std::vector<int> ids, old_rows, old_to;
  std::vector<std::vector<int>> offer_rows(ranks_), offer_to(ranks_);
  std::size_t c = 0;
  auto take_offers_below = [&](int limit) {
    for (; c < offer_id.size() && offer_id[c] < limit; ++c)
      if (near[c]) {
        offer_rows[offer_rank[c]].push_back(offer_row[c]);
        offer_to[offer_rank[c]].push_back(static_cast<int>(ids.size()));
        ids.push_back(offer_id[c]);
      }
  };
  take_offers_below(starts_[rank_]);
  for (int i : owned_rows_) {
    old_rows.push_back(i);
    old_to.push_back(static_cast<int>(ids.size()));
    ids.push_back(ids_[i]);
  }
  take_offers_below(total_);

  typename HaloHook<Dim>::Regathered result;
  result.particles = Particles<Dim>(static_cast<int>(ids.size()));
  copy_particle_rows(p, old_rows, result.particles, old_to);
  for (int s = 0; s < ranks_; ++s)
    if (!offer_rows[s].empty()) copy_particle_rows(offers[s], offer_rows[s], result.particles, offer_to[s]);
  result.from_old.resize(ids.size());
  for (std::size_t r = 0; r < ids.size(); ++r) {
    const auto old = std::lower_bound(ids_.begin(), ids_.end(), ids[r]);
    result.from_old[r] = old != ids_.end() && *old == ids[r] ? static_cast<int>(old - ids_.begin()) : -1;
    arrivals_ += result.from_old[r] < 0;
  }
  adopt(ids);
  ++regathers_;
  communication_seconds_ += MPI_Wtime() - start;
  return result;
}

template <int Dim>
double MpiHalo<Dim>::max_over_ranks(double value) {
  double result = value;
  MPI_Allreduce(&value, &result, 1, MPI_DOUBLE, MPI_MAX, comm_);
  return result;
}

template <int Dim>
double MpiHalo<Dim>::min_over_ranks(double value) {
  double result = value;
  MPI_Allreduce(&value, &result, 1, MPI_DOUBLE, MPI_MIN, comm_);
  return result;
}

template <int Dim>
void MpiHalo<Dim>::sum_walls(const WallPartials& partials, int slots, double* sums) {
  const double start = MPI_Wtime();
  // The active rows of the owned particles: global id, slot, the columns. Every rank gathers
  // all of them, ranks in order: ascending global id, as in one process.
  const auto value = mirror_on_host(partials.value);
  const auto active = mirror_on_host(partials.active);
  const int columns = static_cast<int>(value.extent(2));
  const int row = 2 + columns;
  std::vector<double> mine;
  for (int o = 0; o < owned_; ++o)
    for (int w = 0; w < slots; ++w) {
      const int i = owned_rows_[o];
      if (!active(i, w)) continue;
      mine.push_back(starts_[rank_] + o);
      mine.push_back(w);
      for (int k = 0; k < columns; ++k) mine.push_back(value(i, w, k));
    }
  int count = static_cast<int>(mine.size());
  std::vector<int> counts(ranks_), offsets(ranks_, 0);
  MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_);
  for (int r = 1; r < ranks_; ++r) offsets[r] = offsets[r - 1] + counts[r - 1];
  std::vector<double> rows(offsets.back() + counts.back());
  MPI_Allgatherv(mine.data(), count, MPI_DOUBLE, rows.data(), counts.data(), offsets.data(), MPI_DOUBLE, comm_);
  // sum_wall_partials's arithmetic (kernels/walls.cpp): each block from 0 in id order, then
  // every block, empty ones too, in block order.
  const int blocks = (total_ + kWallBlock - 1) / kWallBlock;
  std::vector<double> block(static_cast<std::size_t>(blocks) * slots * columns, 0.0);
  for (std::size_t r = 0; r < rows.size(); r += row) {
    const int id = static_cast<int>(rows[r]), w = static_cast<int>(rows[r + 1]);
    double* s = &block[(static_cast<std::size_t>(id / kWallBlock) * slots + w) * columns];
    for (int k = 0; k < columns; ++k) s[k] += rows[r + 2 + k];
  }
  for (int k = 0; k < slots * columns; ++k) sums[k] = 0.0;
  for (int b = 0; b < blocks; ++b)
    for (int w = 0; w < slots; ++w)
      for (int k = 0; k < columns; ++k) sums[w * columns + k] += block[(static_cast<std::size_t>(b) * slots + w) * columns + k];
  communication_seconds_ += MPI_Wtime() - start;
}

template <int Dim>
void MpiHalo<Dim>::sum_over_ranks(double* values, int count) {
  MPI_Allreduce(MPI_IN_PLACE, values, count, MPI_DOUBLE, MPI_SUM, comm_);
}

template <int Dim>
void MpiHalo<Dim>::sum_over_ranks(long* values, int count) {
  MPI_Allreduce(MPI_IN_PLACE, values, count, MPI_LONG, MPI_SUM, comm_);
}

template <int Dim>
std::vector<double> MpiHalo<Dim>::gather(const std::vector<double>& values, bool on_every_rank) {
  const double start = MPI_Wtime();
  int count = static_cast<int>(values.size());
  std::vector<int> counts(ranks_);
  if (on_every_rank) MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_);
  else MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm_);
  const std::vector<int> offsets = offsets_of(counts);
  const bool receives = on_every_rank || rank_ == 0;
  std::vector<double> all(receives ? offsets.back() + counts.back() : 0);
  if (on_every_rank)
    MPI_Allgatherv(values.data(), count, MPI_DOUBLE, all.data(), counts.data(), offsets.data(), MPI_DOUBLE, comm_);
  else
    MPI_Gatherv(values.data(), count, MPI_DOUBLE, all.data(), counts.data(), offsets.data(), MPI_DOUBLE, 0, comm_);
  communication_seconds_ += MPI_Wtime() - start;
  return all;
}

template class MpiHalo<2>;
template class MpiHalo<3>;

namespace {

// Each rank on its own GPU: the node-local rank modulo the devices it sees, through
// KOKKOS_DEVICE_ID, which Kokkos 3.4 and 4.x both read at initialisation; unless that is set
// already (a launcher that gives each rank one device shows it one, and 0 is then its id).
void choose_device() {
#if defined(KOKKOS_ENABLE_CUDA) || defined(KOKKOS_ENABLE_HIP)
  if (std::getenv("KOKKOS_DEVICE_ID")) return;
  const char* local = nullptr;
  for (const char* name : {"OMPI_COMM_WORLD_LOCAL_RANK", "MPI_LOCALRANKID", "MV2_COMM_WORLD_LOCAL_RANK", "SLURM_LOCALID",
                           "PMIX_LOCAL_RANK"})
    if ((local = std::getenv(name))) break;
  if (!local) return;
  int devices = 0;
#if defined(KOKKOS_ENABLE_CUDA)
  if (cudaGetDeviceCount(&devices) != cudaSuccess) return;
#else
  if (hipGetDeviceCount(&devices) != hipSuccess) return;
#endif
  if (devices > 0) setenv("KOKKOS_DEVICE_ID", std::to_string(std::atoi(local) % devices).c_str(), 1);
#endif
}

}  // namespace

MpiLaunch::MpiLaunch(int& argc, char**& argv) {
  if (!launched_by_mpirun()) return;
  MPI_Init(&argc, &argv);
  maker_ = std::make_unique<MpiHaloMaker>();
  choose_device();  // before Kokkos is initialised
}

MpiLaunch::~MpiLaunch() {
  if (maker_) MPI_Finalize();
}

void MpiLaunch::abort(int code) const {
  if (maker_) MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

MpiHaloMaker::MpiHaloMaker() {
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks_);
}

std::shared_ptr<HaloHook<2>> MpiHaloMaker::make(const Particles<2>& all, double reach, const std::vector<int>& ids) const {
  if (ids.empty()) return std::make_shared<MpiHalo<2>>(MPI_COMM_WORLD, all, reach);
  return std::make_shared<MpiHalo<2>>(MPI_COMM_WORLD, all, reach, 0.0, ids);
}

std::shared_ptr<HaloHook<3>> MpiHaloMaker::make(const Particles<3>& all, double reach, const std::vector<int>& ids) const {
  if (ids.empty()) return std::make_shared<MpiHalo<3>>(MPI_COMM_WORLD, all, reach);
  return std::make_shared<MpiHalo<3>>(MPI_COMM_WORLD, all, reach, 0.0, ids);
}

}  // namespace fjdem
