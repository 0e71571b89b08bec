// The HaloHook of a model run by several MPI ranks (docs/scaling.md), built with FJDEM_ENABLE_MPI.
// Ranks own contiguous ranges of global ids. Packs are written along a space-filling curve, so a
// range is a compact region. Each rank also holds ghosts: every particle of another rank within
// `reach + margin` of one of its own at the start. Pairs between an owned particle and a ghost
// are computed on both ranks, from the same bits, so no force travels back. The ghost set is
// fixed for the run. At each neighbour rebuild, check_ghosts verifies that no particle has moved
// more than margin / 2 since the start. Within that bound no pair that a contact of an owned
// particle can reach lies outside the rank (two particles more than reach + margin apart at the
// start, each moved by less than margin / 2, are still more than `reach` apart). Beyond it the
// run stops with a message; re-partitioning and migration are not built yet (issue 21).
#pragma once
#include <mpi.h>

#include <vector>

#include "core/halo_hook.hpp"

namespace fjdem {

template <int Dim>
class MpiHalo : public HaloHook<Dim> {
 public:
  // `all`: the whole model, the same on every rank (host or device Views). `reach`: the furthest
  // a listed pair reaches, 2 r_max + range + skin.
  MpiHalo(MPI_Comm comm, const Particles<Dim>& all, double reach, double margin);

  // This rank's particles, owned and ghosts, in ascending global id: what its Simulation runs on.
  const Particles<Dim>& local_particles() const { return local_; }
  int owned_count() const { return owned_; }
  int ghost_count() const { return local_.count - owned_; }
  // The first global id of each rank, and the total count after the last.
  const std::vector<int>& range_starts() const { return starts_; }
  // Wall-clock seconds spent in this rank's exchanges and wall sums (packing, MPI, unpacking).
  double communication_seconds() const { return communication_seconds_; }

  const Kokkos::View<int*>& global_ids() const override { return global_id_; }
  const Kokkos::View<unsigned char*>& ghosts() const override { return ghost_; }
  void exchange(Particles<Dim>& p) override;
  void check_ghosts(const Particles<Dim>& p) override;
  double max_over_ranks(double value) override;
  double min_over_ranks(double value) override;
  void sum_walls(const WallPartials& partials, int slots, double* sums) override;

 private:
  static constexpr int kStateDoubles = 2 * Dim + kSpinDim<Dim>;  // x, v, omega

  MPI_Comm comm_;
  int rank_ = 0, ranks_ = 1, owned_ = 0, total_ = 0;
  double margin_ = 0, communication_seconds_ = 0;
  std::vector<int> starts_;
  Particles<Dim> local_;
  Kokkos::View<int*> global_id_;
  Kokkos::View<unsigned char*> ghost_;
  typename Particles<Dim>::Vectors x_at_start_;
  // Local indices of the owned particles each rank needs (send), and of the ghosts each rank
  // sends (receive), rank by rank; the counts and offsets in doubles for MPI_Alltoallv.
  std::vector<int> send_index_, receive_index_;
  std::vector<int> send_counts_, send_offsets_, receive_counts_, receive_offsets_;
  std::vector<double> send_buffer_, receive_buffer_;
  std::vector<int> owned_rows_;  // local index of each owned particle, ascending
};

extern template class MpiHalo<2>;
extern template class MpiHalo<3>;

}  // namespace fjdem
