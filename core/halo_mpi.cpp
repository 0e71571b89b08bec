#include "core/halo_mpi.hpp"

#include <algorithm>
#include <cmath>

#include "core/transfer.hpp"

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

// A particle's whole state in a message: global id, x, v, omega, radius, mass, inertia, fixed.
template <int Dim>
constexpr int kParticleDoubles = 1 + 2 * Dim + kSpinDim<Dim> + 4;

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
  const int count = static_cast<int>(ids.size());
  local_ = Particles<Dim>(count);
  const auto x = mirror_on_host(all.x);
  const auto v = mirror_on_host(all.v), force = mirror_on_host(all.force);
  const auto omega = mirror_on_host(all.omega), moment = mirror_on_host(all.moment);
  const auto radius = mirror_on_host(all.radius), mass = mirror_on_host(all.mass);
  const auto inertia = mirror_on_host(all.inertia);
  const auto fixed = mirror_on_host(all.fixed);
  auto lx = Kokkos::create_mirror_view(local_.x), lv = Kokkos::create_mirror_view(local_.v);
  auto lf = Kokkos::create_mirror_view(local_.force);
  auto lo = Kokkos::create_mirror_view(local_.omega), lm = Kokkos::create_mirror_view(local_.moment);
  auto lr = Kokkos::create_mirror_view(local_.radius), lmass = Kokkos::create_mirror_view(local_.mass);
  auto li = Kokkos::create_mirror_view(local_.inertia);
  auto lfix = Kokkos::create_mirror_view(local_.fixed);
  for (int r = 0; r < count; ++r) {
    const int i = ids[r];
    for (int k = 0; k < Dim; ++k) {
      lx(r, k) = x(i, k);
      lv(r, k) = v(i, k);
      lf(r, k) = force(i, k);
    }
    for (int k = 0; k < kSpinDim<Dim>; ++k) {
      lo(r, k) = omega(i, k);
      lm(r, k) = moment(i, k);
    }
    lr(r) = radius(i);
    lmass(r) = mass(i);
    li(r) = inertia(i);
    lfix(r) = fixed(i);
  }
  copy_to_device(local_.x, lx);
  copy_to_device(local_.v, lv);
  copy_to_device(local_.force, lf);
  copy_to_device(local_.omega, lo);
  copy_to_device(local_.moment, lm);
  copy_to_device(local_.radius, lr);
  copy_to_device(local_.mass, lmass);
  copy_to_device(local_.inertia, li);
  copy_to_device(local_.fixed, lfix);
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
  constexpr int spin = kSpinDim<Dim>, row = kParticleDoubles<Dim>;
  const auto x = mirror_on_host(p.x), v = mirror_on_host(p.v), omega = mirror_on_host(p.omega);
  const auto radius = mirror_on_host(p.radius), mass = mirror_on_host(p.mass), inertia = mirror_on_host(p.inertia);
  const auto fixed = mirror_on_host(p.fixed);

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
  std::vector<std::vector<double>> outgoing(ranks_);
  for (int s = 0; s < ranks_; ++s) {
    if (s == rank_) continue;
    const double* b = &boxes[2 * Dim * s];
    for (int o = 0; o < owned_; ++o) {
      const int i = owned_rows_[o];
      double d2 = 0;
      for (int k = 0; k < Dim; ++k) {
        const double gap = std::max({b[k] - x(i, k), x(i, k) - b[Dim + k], 0.0});
        d2 += gap * gap;
      }
      if (d2 >= width_ * width_) continue;
      auto& out = outgoing[s];
      out.push_back(starts_[rank_] + o);
      for (int k = 0; k < Dim; ++k) out.push_back(x(i, k));
      for (int k = 0; k < Dim; ++k) out.push_back(v(i, k));
      for (int k = 0; k < spin; ++k) out.push_back(omega(i, k));
      out.insert(out.end(), {radius(i), mass(i), inertia(i), static_cast<double>(fixed(i))});
    }
  }
  std::vector<int> send_counts(ranks_), receive_counts(ranks_);
  std::vector<double> send;
  for (int s = 0; s < ranks_; ++s) {
    send_counts[s] = static_cast<int>(outgoing[s].size());
    send.insert(send.end(), outgoing[s].begin(), outgoing[s].end());
  }
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, receive_counts.data(), 1, MPI_INT, comm_);
  const std::vector<int> send_offsets = offsets_of(send_counts), receive_offsets = offsets_of(receive_counts);
  std::vector<double> received(receive_offsets.back() + receive_counts.back());
  MPI_Alltoallv(send.data(), send_counts.data(), send_offsets.data(), MPI_DOUBLE, received.data(),
                receive_counts.data(), receive_offsets.data(), MPI_DOUBLE, comm_);
  const std::size_t offered = received.size() / row;
  std::vector<double> offered_x;
  for (std::size_t c = 0; c < offered; ++c)
    for (int k = 0; k < Dim; ++k) offered_x.push_back(received[c * row + 1 + k]);
  const std::vector<char> near = within<Dim>(owned_x, offered_x, width_);

  // The new local set: the owned particles and the near offers, merged by global id (the offers
  // come rank after rank, each in ascending id: ascending overall).
  std::vector<int> ids;
  std::vector<int> source;  // >= 0: old local index of an owned particle; < 0: -(offer + 1)
  std::size_t c = 0;
  auto take_offers_below = [&](int limit) {
    for (; c < offered && static_cast<int>(received[c * row]) < limit; ++c)
      if (near[c]) {
        ids.push_back(static_cast<int>(received[c * row]));
        source.push_back(-static_cast<int>(c) - 1);
      }
  };
  take_offers_below(starts_[rank_]);
  for (int o = 0; o < owned_; ++o) {
    ids.push_back(starts_[rank_] + o);
    source.push_back(owned_rows_[o]);
  }
  take_offers_below(total_);

  typename HaloHook<Dim>::Regathered result;
  const int count = static_cast<int>(ids.size());
  result.particles = Particles<Dim>(count);
  Particles<Dim>& q = result.particles;
  auto qx = Kokkos::create_mirror_view(q.x), qv = Kokkos::create_mirror_view(q.v);
  auto qo = Kokkos::create_mirror_view(q.omega), qr = Kokkos::create_mirror_view(q.radius);
  auto qm = Kokkos::create_mirror_view(q.mass), qi = Kokkos::create_mirror_view(q.inertia);
  auto qfix = Kokkos::create_mirror_view(q.fixed);
  auto qf = Kokkos::create_mirror_view(q.force), qmom = Kokkos::create_mirror_view(q.moment);
  Kokkos::deep_copy(qf, 0.0);
  Kokkos::deep_copy(qmom, 0.0);
  const auto force = mirror_on_host(p.force), moment = mirror_on_host(p.moment);
  result.from_old.resize(count);
  for (int r = 0; r < count; ++r) {
    const auto old = std::lower_bound(ids_.begin(), ids_.end(), ids[r]);
    result.from_old[r] = old != ids_.end() && *old == ids[r] ? static_cast<int>(old - ids_.begin()) : -1;
    arrivals_ += result.from_old[r] < 0;
    if (source[r] >= 0) {
      const int i = source[r];
      for (int k = 0; k < Dim; ++k) {
        qx(r, k) = x(i, k);
        qv(r, k) = v(i, k);
        qf(r, k) = force(i, k);
      }
      for (int k = 0; k < spin; ++k) {
        qo(r, k) = omega(i, k);
        qmom(r, k) = moment(i, k);
      }
      qr(r) = radius(i);
      qm(r) = mass(i);
      qi(r) = inertia(i);
      qfix(r) = fixed(i);
    } else {
      const double* in = &received[(-source[r] - 1) * row + 1];
      for (int k = 0; k < Dim; ++k) qx(r, k) = *in++;
      for (int k = 0; k < Dim; ++k) qv(r, k) = *in++;
      for (int k = 0; k < spin; ++k) qo(r, k) = *in++;
      qr(r) = in[0];
      qm(r) = in[1];
      qi(r) = in[2];
      qfix(r) = static_cast<int>(in[3]);
    }
  }
  copy_to_device(q.x, qx);
  copy_to_device(q.v, qv);
  copy_to_device(q.omega, qo);
  copy_to_device(q.radius, qr);
  copy_to_device(q.mass, qm);
  copy_to_device(q.inertia, qi);
  copy_to_device(q.fixed, qfix);
  copy_to_device(q.force, qf);
  copy_to_device(q.moment, qmom);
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

template class MpiHalo<2>;
template class MpiHalo<3>;

}  // namespace fjdem
