// A laboratory test from a scene: pack (or load) the specimen, install flat joints, confine it
// isotropically and drive the platens (spec: specimen-and-loading.md, Loading), writing the
// time series and the crack catalogue, and analysing the curve at the end. The stages are
// lab/laboratory_test.hpp, what they write lab/recorder.hpp, the tables lab/tables.hpp and the
// summary lab/summary.hpp; here are the entry points.
#pragma once
#include <string>
#include <vector>

#include "io/scene.hpp"
#include "lab/summary.hpp"
#include "lab/tables.hpp"

namespace fjdem {

struct HaloMaker;  // core/halo_hook.hpp

struct RunOptions {
  std::string output;  // overrides output.file when not empty
  bool quiet = false;
  bool pack_only = false;  // stop after packing (fjdem pack)
  std::string restart;     // a checkpoint to go on from (fjdem run --restart, docs/checkpoint.md)
  // A run over several processes (fjdem run under mpirun; docs/scaling.md): every rank calls
  // run_scene with the same scene and options; rank 0 writes the output and shows the progress.
  const HaloMaker* halos = nullptr;
};

RunSummary run_scene(const Scene& scene, const RunOptions& options);

// Runs the scene once per value of `key` (e.g. loading.confining_stress), packing once; prints
// nothing, returns the summaries in order. Outputs go to <stem>_<k>.h5.
std::vector<RunSummary> run_series(const Scene& scene, const std::string& key, const std::vector<std::string>& values,
                                   const RunOptions& options);

}  // namespace fjdem
