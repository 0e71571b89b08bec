#include "core/halo_mpi.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/errors.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace {

// Rows `rows` of a View into a new View of those rows, on the host side of both.
template <class View>
View select_rows(const View& from, const std::vector<int>& rows, const char* label) {
  const auto source = mirror_on_host(from);
  View to(std::string(label), rows.size());
  auto target = Kokkos::create_mirror_view(to);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if constexpr (static_cast<int>(View::rank) == 1) target(r) = source(rows[r]);
    else
      for (std::size_t k = 0; k < source.extent(1); ++k) target(r, k) = source(rows[r], k);
  }
  copy_to_device(to, target);
  return to;
}

std::vector<int> offsets_of(const std::vector<int>& counts) {
  std::vector<int> offsets(counts.size(), 0);
  for (std::size_t k = 1; k < counts.size(); ++k) offsets[k] = offsets[k - 1] + counts[k - 1];
  return offsets;
}

}  // namespace

template <int Dim>
MpiHalo<Dim>::MpiHalo(MPI_Comm comm, const Particles<Dim>& all, double reach, double margin)
    : comm_(comm), margin_(margin) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &ranks_);
  const int n = total_ = all.count;
  starts_.resize(ranks_ + 1);
  for (int r = 0; r <= ranks_; ++r) starts_[r] = static_cast<int>(static_cast<long>(n) * r / ranks_);
  const int first = starts_[rank_], end = starts_[rank_ + 1];
  owned_ = end - first;

  // Ghosts: every particle of another rank within reach + margin of an owned one, found on a
  // grid of cells that wide.
  const auto x = mirror_on_host(all.x);
  const double width = reach + margin;
  double lo[Dim], hi[Dim];
  for (int k = 0; k < Dim; ++k) {
    lo[k] = hi[k] = n > 0 ? x(0, k) : 0.0;
    for (int i = 1; i < n; ++i) {
      lo[k] = std::min(lo[k], x(i, k));
      hi[k] = std::max(hi[k], x(i, k));
    }
  }
  int cells[Dim];
  long cell_count = 1;
  for (int k = 0; k < Dim; ++k) {
    cells[k] = std::max(1, static_cast<int>((hi[k] - lo[k]) / width));
    cell_count *= cells[k];
  }
  auto cell_of = [&](int i, int k) { return std::min(cells[k] - 1, static_cast<int>((x(i, k) - lo[k]) / width)); };
  auto flat = [&](const int* c) {
    long f = 0;
    for (int k = Dim - 1; k >= 0; --k) f = f * cells[k] + c[k];
    return f;
  };
  std::vector<int> cell_start(cell_count + 1, 0), in_cell(n);
  for (int i = 0; i < n; ++i) {
    int c[Dim];
    for (int k = 0; k < Dim; ++k) c[k] = cell_of(i, k);
    ++cell_start[flat(c) + 1];
  }
  for (long c = 0; c < cell_count; ++c) cell_start[c + 1] += cell_start[c];
  {
    std::vector<int> fill(cell_start.begin(), cell_start.end() - 1);
    for (int i = 0; i < n; ++i) {
      int c[Dim];
      for (int k = 0; k < Dim; ++k) c[k] = cell_of(i, k);
      in_cell[fill[flat(c)]++] = i;
    }
  }
  std::vector<char> needed(n, 0);
  for (int i = first; i < end; ++i) {
    int c[Dim];
    for (int k = 0; k < Dim; ++k) c[k] = cell_of(i, k);
    int d[Dim];
    for (int k = 0; k < Dim; ++k) d[k] = -1;
    while (true) {  // the 3^Dim cells around
      int nc[Dim];
      bool inside = true;
      for (int k = 0; k < Dim; ++k) {
        nc[k] = c[k] + d[k];
        inside = inside && nc[k] >= 0 && nc[k] < cells[k];
      }
      if (inside) {
        const long f = flat(nc);
        for (int s = cell_start[f]; s < cell_start[f + 1]; ++s) {
          const int j = in_cell[s];
          if ((j >= first && j < end) || needed[j]) continue;
          double r2 = 0;
          for (int k = 0; k < Dim; ++k) r2 += (x(i, k) - x(j, k)) * (x(i, k) - x(j, k));
          if (r2 < width * width) needed[j] = 1;
        }
      }
      int k = 0;
      while (k < Dim && d[k] == 1) d[k++] = -1;
      if (k == Dim) break;
      ++d[k];
    }
  }

  // The local particles in ascending global id, every field copied.
  std::vector<int> rows;
  for (int j = 0; j < n; ++j) {
    if (j >= first && j < end) owned_rows_.push_back(static_cast<int>(rows.size()));
    if ((j >= first && j < end) || needed[j]) rows.push_back(j);
  }
  local_.count = static_cast<int>(rows.size());
  local_.x = select_rows(all.x, rows, "x");
  local_.v = select_rows(all.v, rows, "v");
  local_.force = select_rows(all.force, rows, "force");
  local_.omega = select_rows(all.omega, rows, "omega");
  local_.moment = select_rows(all.moment, rows, "moment");
  local_.radius = select_rows(all.radius, rows, "radius");
  local_.mass = select_rows(all.mass, rows, "mass");
  local_.inertia = select_rows(all.inertia, rows, "inertia");
  local_.fixed = select_rows(all.fixed, rows, "fixed");
  global_id_ = Kokkos::View<int*>("global_id", rows.size());
  ghost_ = Kokkos::View<unsigned char*>("ghost", rows.size());
  {
    auto id = Kokkos::create_mirror_view(global_id_);
    auto ghost = Kokkos::create_mirror_view(ghost_);
    for (std::size_t r = 0; r < rows.size(); ++r) {
      id(r) = rows[r];
      ghost(r) = rows[r] < first || rows[r] >= end;
    }
    copy_to_device(global_id_, id);
    copy_to_device(ghost_, ghost);
  }
  x_at_start_ = typename Particles<Dim>::Vectors("x_at_start", local_.count);
  Kokkos::deep_copy(x_at_start_, local_.x);

  // The exchange plan. Ghosts in ascending id come grouped by owner, in rank order; each owner
  // learns which of its particles a rank wants from the ids it is sent.
  std::vector<int> request_counts(ranks_, 0), requested;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (rows[r] >= first && rows[r] < end) continue;
    const int owner = static_cast<int>(std::upper_bound(starts_.begin(), starts_.end(), rows[r]) - starts_.begin()) - 1;
    ++request_counts[owner];
    requested.push_back(rows[r]);
    receive_index_.push_back(static_cast<int>(r));
  }
  std::vector<int> wanted_counts(ranks_, 0);
  MPI_Alltoall(request_counts.data(), 1, MPI_INT, wanted_counts.data(), 1, MPI_INT, comm_);
  const std::vector<int> request_offsets = offsets_of(request_counts), wanted_offsets = offsets_of(wanted_counts);
  std::vector<int> wanted(wanted_offsets.back() + wanted_counts.back());
  MPI_Alltoallv(requested.data(), request_counts.data(), request_offsets.data(), MPI_INT, wanted.data(),
                wanted_counts.data(), wanted_offsets.data(), MPI_INT, comm_);
  for (int id : wanted) send_index_.push_back(static_cast<int>(std::lower_bound(rows.begin(), rows.end(), id) - rows.begin()));
  for (int r = 0; r < ranks_; ++r) {
    send_counts_.push_back(wanted_counts[r] * kStateDoubles);
    receive_counts_.push_back(request_counts[r] * kStateDoubles);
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
void MpiHalo<Dim>::check_ghosts(const Particles<Dim>& p) {
  const auto x = mirror_on_host(p.x);
  const auto x0 = mirror_on_host(x_at_start_);
  const auto ghost = mirror_on_host(ghost_);
  double moved = 0;
  for (int i = 0; i < p.count; ++i) {
    if (ghost(i)) continue;  // its owner checks it
    double d2 = 0;
    for (int k = 0; k < Dim; ++k) d2 += (x(i, k) - x0(i, k)) * (x(i, k) - x0(i, k));
    moved = std::max(moved, std::sqrt(d2));
  }
  moved = max_over_ranks(moved);
  if (moved >= 0.5 * margin_) {
    std::ostringstream msg;
    msg << "a particle has moved " << moved << " m since the start, at least half the ghost margin " << margin_
        << " m: the ghosts chosen at the start may miss a contact (re-partitioning is not built yet; give a larger margin)";
    throw RuntimeError(msg.str());
  }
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

template class MpiHalo<2>;
template class MpiHalo<3>;

}  // namespace fjdem
