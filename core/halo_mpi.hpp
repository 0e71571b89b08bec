// The HaloHook of a model run by several MPI ranks (docs/scaling.md), built with FJDEM_ENABLE_MPI.
// Ranks own contiguous ranges of global ids. Packs are written along a space-filling curve, so a
// range is a compact region. Each rank also holds ghosts: every particle of another rank within
// `reach` (the Verlet list's: 2 r_max + range + skin) of one of its own, chosen at the start and
// again at every neighbour rebuild, when the list is built anew. A pair with history was listed
// at the rebuild before, so its ghost was there then and the pair's state is the rank's own; a
// pair new to the list has none. Pairs between an owned particle and a ghost are computed on both
// ranks from the same bits, so no force travels back.
#pragma once
#include <mpi.h>

#include <vector>

#include "core/halo_hook.hpp"

namespace fjdem {

template <int Dim>
class MpiHalo : public HaloHook<Dim> {
 public:
  // `all`: the whole model, the same on every rank (host or device Views). `reach`: the furthest
  // a listed pair reaches; `margin`: extra ghost width (not needed for correctness).
  MpiHalo(MPI_Comm comm, const Particles<Dim>& all, double reach, double margin = 0.0);
  // A restart: the local particles a checkpoint recorded (ids()), taken from `all` (whose state
  // the checkpoint then overwrites).
  MpiHalo(MPI_Comm comm, const Particles<Dim>& all, double reach, double margin, const std::vector<int>& ids);
  // Global ids of the local particles, ascending (what a checkpoint records).
  const std::vector<int>& ids() const { return ids_; }

  // This rank's particles at the start, owned and ghosts, in ascending global id: what its
  // Simulation is built on.
  const Particles<Dim>& local_particles() const override { return local_; }
  int owned_count() const { return owned_; }
  int ghost_count() const { return static_cast<int>(ids_.size()) - owned_; }
  // The most ghosts this rank has held, and how many times they were chosen again.
  int most_ghosts() const { return most_ghosts_; }
  int regathers() const { return regathers_; }
  // Ghosts that were not on this rank before a regather, summed over the regathers.
  long arrivals() const { return arrivals_; }
  // The first global id of each rank, and the total count after the last.
  const std::vector<int>& range_starts() const { return starts_; }
  // Wall-clock seconds spent in this rank's exchanges, wall sums and regathers.
  double communication_seconds() const { return communication_seconds_; }

  const Kokkos::View<int*>& global_ids() const override { return global_id_; }
  const Kokkos::View<unsigned char*>& ghosts() const override { return ghost_; }
  void exchange(Particles<Dim>& p) override;
  typename HaloHook<Dim>::Regathered choose_ghosts(const Particles<Dim>& p) override;
  double max_over_ranks(double value) override;
  void sum_over_ranks(double* values, int count) override;
  void sum_over_ranks(long* values, int count) override;
  int total_particles() const override { return total_; }
  double min_over_ranks(double value) override;
  void sum_walls(const WallPartials& partials, int slots, double* sums) override;
  int rank() const override { return rank_; }
  int ranks() const override { return ranks_; }
  const std::vector<int>& owned_rows() const override { return owned_rows_; }
  std::vector<double> gather(const std::vector<double>& values, bool on_every_rank) override;

 private:
  static constexpr int kStateDoubles = 2 * Dim + kSpinDim<Dim>;  // x, v, omega
  // The ranges of the ranks.
  void partition(int particles);
  // local_ made of the rows `ids` (ascending) of `all`, then adopt(ids).
  void take_rows(const Particles<Dim>& all, const std::vector<int>& ids);
  // The local ids (ascending) and their views and exchange plan.
  void adopt(const std::vector<int>& ids);

  MPI_Comm comm_;
  int rank_ = 0, ranks_ = 1, owned_ = 0, total_ = 0, most_ghosts_ = 0, regathers_ = 0;
  long arrivals_ = 0;
  double width_ = 0, communication_seconds_ = 0;
  std::vector<int> starts_;
  Particles<Dim> local_;
  std::vector<int> ids_;         // global id of each local particle, ascending
  std::vector<int> owned_rows_;  // local index of each owned particle, ascending
  Kokkos::View<int*> global_id_;
  Kokkos::View<unsigned char*> ghost_;
  // Local indices of the owned particles each rank needs (send), and of the ghosts each rank
  // sends (receive), rank by rank; the counts and offsets in doubles for MPI_Alltoallv.
  std::vector<int> send_index_, receive_index_;
  std::vector<int> send_counts_, send_offsets_, receive_counts_, receive_offsets_;
  std::vector<double> send_buffer_, receive_buffer_;
};

extern template class MpiHalo<2>;
extern template class MpiHalo<3>;

// The halos of MPI_COMM_WORLD's ranks (MPI initialised by the caller).
class MpiHaloMaker : public HaloMaker {
 public:
  MpiHaloMaker();
  int rank() const override { return rank_; }
  int ranks() const override { return ranks_; }
  std::shared_ptr<HaloHook<2>> make(const Particles<2>& all, double reach, const std::vector<int>& ids) const override;
  std::shared_ptr<HaloHook<3>> make(const Particles<3>& all, double reach, const std::vector<int>& ids) const override;

 private:
  int rank_ = 0, ranks_ = 1;
};

// MPI for a process that mpirun started (apps/fjdem.cpp): initialised when the environment says
// so (launched_by_mpirun), finalised at the end; with CUDA or HIP each rank is given its own GPU
// (the node-local rank modulo the devices). Outside mpirun nothing is initialised and the
// process runs as it would without MPI.
class MpiLaunch {
 public:
  MpiLaunch(int& argc, char**& argv);
  ~MpiLaunch();
  MpiLaunch(const MpiLaunch&) = delete;
  MpiLaunch& operator=(const MpiLaunch&) = delete;
  // The ranks' halos; null outside mpirun.
  const HaloMaker* halos() const { return maker_.get(); }
  int rank() const { return maker_ ? maker_->rank() : 0; }
  int ranks() const { return maker_ ? maker_->ranks() : 1; }
  // Every rank stopped with `code` (after an error that not every rank may have met).
  [[noreturn]] void abort(int code) const;

 private:
  std::unique_ptr<MpiHaloMaker> maker_;
};

}  // namespace fjdem
