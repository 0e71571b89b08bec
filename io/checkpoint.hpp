// Checkpoints: the whole state of a run in one HDF5 file (docs/checkpoint.md), so that
// `fjdem run SCENE --restart FILE` goes on as if the run had never stopped (bit for bit on one
// backend). Each part of a run saves its own group through a StateWriter (core/state_archive.hpp) and reads it back
// through a StateReader; an optional part (acoustic emission, membrane, DIC) offers
//     void save_checkpoint(StateWriter&) const;
//     void load_checkpoint(StateReader&);
// and Simulation / LaboratoryTest call them inside a group of the part's name when the scene
// has it.
//
// Safety: a checkpoint is written to FILE.tmp in the same folder, sealed with a checksum of
// every byte (in the HDF5 user block at the start of the file), flushed to disk with fsync and
// renamed over FILE; a kill at any moment leaves the previous checkpoint whole. The reader
// verifies the seal before HDF5 touches the file, so a truncated or damaged checkpoint is refused
// with an InputError naming the file and what is wrong.
//
// Also here: the check that the run's files can be written before any step runs. The SIGINT /
// SIGTERM flag the time loops poll is io/signals.hpp.
#pragma once
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/state_archive.hpp"
#include "io/signals.hpp"

namespace fjdem {

// Writes one checkpoint. Nothing appears under `path` until commit(); a writer destroyed before
// it removes its temporary file.
class CheckpointWriter final : public StateWriter {
 public:
  explicit CheckpointWriter(const std::string& path);
  ~CheckpointWriter() override;

  using StateWriter::value;
  void value(const std::string& name, double v) override;
  void value(const std::string& name, const std::string& v) override;
  void strings(const std::string& name, const std::vector<std::string>& values) override;

  // Closes the file, seals it, fsyncs it and renames it to the checkpoint's path.
  void commit();
  // Bytes of the committed file.
  std::uint64_t bytes() const;

 private:
  void enter(const std::string& name) override;
  void leave() override;
  void integer(const std::string& name, std::int64_t v) override;
  void array(const std::string& name, detail::Element element, const std::vector<std::uint64_t>& dims,
             const void* data) override;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Reads one checkpoint; every failure is an InputError naming the file and the missing or
// malformed object.
class CheckpointReader final : public StateReader {
 public:
  // Verifies the seal (size and checksum) and opens the file.
  explicit CheckpointReader(const std::string& path);
  ~CheckpointReader() override;

  bool has_group(const std::string& name) const override;
  double real(const std::string& name) const override;
  std::int64_t integer(const std::string& name) const override;
  std::string text(const std::string& name) const override;
  std::vector<std::uint64_t> shape(const std::string& name) const override;
  std::vector<std::string> strings(const std::string& name) const override;
  const std::string& path() const override;
  [[noreturn]] void fail(const std::string& what) const override;

 private:
  void enter(const std::string& name) override;
  void leave() override;
  void require_shape(const std::string& name, const std::vector<std::uint64_t>& expected) const override;
  [[noreturn]] void wrong_rank(const std::string& name, int rank) const override;
  [[noreturn]] void wrong_record(const std::string& name, std::size_t bytes) const override;
  void array(const std::string& name, detail::Element element, void* out) const override;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Seals a checkpoint file in place (size and checksum of its bytes, written into its user
// block). The writer does this itself; tests use it to build a deliberately faulty checkpoint.
void seal_checkpoint(const std::string& path);

// The default checkpoint beside an output file: RUN.h5 -> RUN.ckpt.h5.
std::string default_checkpoint_path(const std::string& output_path);

// The output as it was at a checkpoint, beside the checkpoint: RUN.ckpt.h5 -> RUN.ckpt.output.h5.
// A kill inside a flush can leave the output's own metadata torn past repair; a restart puts
// this copy back in its place instead of trusting it (docs/checkpoint.md, Guarantees).
std::string output_copy_path(const std::string& checkpoint_path);

// Copies the file `from` to `to` so that a kill at any moment leaves either the old `to` or the
// whole new one: written to TO.tmp, fsynced, renamed over `to`, the folder fsynced. Throws
// RuntimeError naming the files when it cannot.
void durable_copy(const std::string& from, const std::string& to);

// ---- Files of a run --------------------------------------------------------------------------

// Before any step runs: the folder of `path` exists, a file can be created in it, and its file
// system has `bytes_needed` bytes free. Throws InputError naming `key` and the path otherwise.
void check_writable(const std::string& key, const std::string& path, std::uint64_t bytes_needed);

}  // namespace fjdem
