// How one process's part of a model run by several (MPI ranks; docs/scaling.md) joins the time
// loop without the loop knowing MPI: Simulation holds one HaloHook and calls it at fixed points of
// a step. Its particles are the rank's own and ghosts (copies of other ranks' particles near its
// own), in ascending global id, so a particle's contacts are gathered in the single process's
// order; the ghosts are chosen again at each neighbour rebuild. The MPI implementation is
// core/halo_mpi.hpp, built with FJDEM_ENABLE_MPI.
#pragma once
#include <Kokkos_Core.hpp>
#include <cstdlib>
#include <memory>
#include <vector>

#include "core/particles.hpp"
#include "kernels/walls.hpp"

namespace fjdem {

template <int Dim>
class HaloHook {
 public:
  virtual ~HaloHook() = default;
  // Global id (the single process's particle index) of each local particle, ascending; on the
  // device: joint draws are keyed by it.
  virtual const Kokkos::View<int*>& global_ids() const = 0;
  // 1 for a ghost, 0 for a particle this rank owns (device): ghosts are left out of wall sums and
  // of the crack record, which their owners make.
  virtual const Kokkos::View<unsigned char*>& ghosts() const = 0;
  // After the drift: the ghosts get their owners' x, v and omega, bit for bit.
  virtual void exchange(Particles<Dim>& p) = 0;
  // At each neighbour rebuild, before the list is built: the ghosts chosen again, every particle
  // of another rank within the list's reach of an owned one now. Returns the new local particles
  // (owned and ghosts in ascending global id, with their present state) and, for each, its index
  // among the old ones (-1: it arrived).
  struct Regathered {
    Particles<Dim> particles;
    std::vector<int> from_old;
  };
  virtual Regathered choose_ghosts(const Particles<Dim>& p) = 0;
  // Decisions every rank must take alike: exact (a maximum or minimum of exact values).
  virtual double max_over_ranks(double value) = 0;
  virtual double min_over_ranks(double value) = 0;
  // Sums of every rank's part, in place: exact for counts; for energies equal to the single
  // process's up to round-off, since the terms are added in another order.
  virtual void sum_over_ranks(double* values, int count) = 0;
  virtual void sum_over_ranks(long* values, int count) = 0;
  // Particles of the whole model.
  virtual int total_particles() const = 0;
  // The wall sums of the whole model into sums(slot * columns + column), on every rank: the owned
  // particles' partial rows, summed as sum_wall_partials sums them in one process (blocks of
  // kWallBlock global ids, each in id order, then the blocks in order), so to the bit.
  virtual void sum_walls(const WallPartials& partials, int slots, double* sums) = 0;

  // This rank's particles at the start (owned and ghosts, ascending global id): what its
  // Simulation is built on.
  virtual const Particles<Dim>& local_particles() const = 0;
  // For the laboratory's output, which rank 0 writes (lab/recorder.cpp):
  virtual int rank() const = 0;
  virtual int ranks() const = 0;
  // The local index of each owned particle, ascending. Ranks own ranges of global ids, rank
  // after rank, so their owned rows put together are every particle in global id order.
  virtual const std::vector<int>& owned_rows() const = 0;
  // Every rank's `values` put together rank after rank: on every rank, or on rank 0 only (empty
  // on the others).
  virtual std::vector<double> gather(const std::vector<double>& values, bool on_every_rank) = 0;
};

// Whether mpirun (Open MPI, or a PMI launcher such as srun) started this process.
inline bool launched_by_mpirun() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK"})
    if (std::getenv(name)) return true;
  return false;
}

// What the laboratory driver asks of the launcher for a run over several processes (fjdem run
// under mpirun, apps/fjdem.cpp): the ranks, and each rank's halo over the whole model `all`
// (the same on every rank) with ghosts out to `reach`: chosen, or at a restart the local
// particles `ids` (global ids, ascending) a checkpoint recorded.
struct HaloMaker {
  virtual ~HaloMaker() = default;
  virtual int rank() const = 0;
  virtual int ranks() const = 0;
  virtual std::shared_ptr<HaloHook<2>> make(const Particles<2>& all, double reach, const std::vector<int>& ids) const = 0;
  virtual std::shared_ptr<HaloHook<3>> make(const Particles<3>& all, double reach, const std::vector<int>& ids) const = 0;
};

}  // namespace fjdem
