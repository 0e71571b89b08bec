// HDF5 output of a run. The file is written in HDF5's single-writer/multiple-reader (SWMR) mode,
// so a killed run leaves a file that opens and holds everything up to the last flush.
// Layout (docs/output.md):
//   /meta           attributes: fjdem version, dimension, backend, threads, seed, time of run
//   /scene/source   the scene file as given (string dataset); /scene/overrides
//   /scene/resolved two string datasets `keys` and `values`: every resolved parameter
//   /specimen       the packed specimen (see SpecimenData)
//   /<table>/<col>  appendable tables of doubles, one 1D dataset per column (e.g. time_series)
//   /frames/step, /frames/time, /frames/<field>   particle frames, first index = frame
//   /<group>/offset, count, <field>  frames of varying size (joint_frames), rows concatenated
// All groups and datasets are declared before start(); afterwards only appends happen.
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "io/scene.hpp"

namespace fjdem {

// A packed specimen: what `fjdem pack` saves and `specimen.load_from` reads back.
struct SpecimenData {
  int dimension = 2;
  std::string shape;          // rectangle | cylinder | prism
  double width = 0, depth = 0, height = 0;  // of the container, m
  std::vector<double> x;      // n * dimension, particle centres, row-major
  std::vector<double> radius; // n
  double porosity = 0;
  double coordination = 0;    // mean contacts per particle
  double locked_in_stress = 0;  // Pa, mean wall stress after relaxation
  double mean_overlap_ratio = 0;  // mean overlap / mean radius over contacts
  int floaters_removed = 0;
  std::uint64_t seed = 0;
  std::size_t count() const { return radius.size(); }
};

struct RunInfo {
  std::string version;
  std::string backend;  // Kokkos default execution space name
  int threads = 1;
};

struct FrameField {
  std::string name;   // e.g. "x", "v", "omega", "radius", "force"
  int components = 1; // per particle
};

// A field of frames whose row count changes from frame to frame (e.g. the joints): `components`
// values per row, stored as int64 when `integer`, else float64.
struct RowField {
  std::string name;
  int components = 1;
  bool integer = false;
};

// The values of one RowField for one frame, row-major: `integer` for an integer field, else `real`.
struct RowValues {
  std::vector<double> real;
  std::vector<std::int64_t> integer;
};

class OutputFile {
 public:
  // Creates (truncates) path and writes /meta and /scene.
  OutputFile(const std::string& path, const Scene& scene, const RunInfo& info);
  // Reopens the output of a run to go on from a checkpoint: the same declarations as when it was
  // created follow (they open what is there, write_specimen does nothing), then start() cuts every
  // appendable dataset back to `sizes` (dataset_sizes() at the checkpoint), dropping what a
  // stopped run wrote after it. InputError when the file is missing or not an fjdem output.
  OutputFile(const std::string& path, const std::map<std::string, std::uint64_t>& sizes);
  ~OutputFile();
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  void write_specimen(const SpecimenData& specimen);
  // Declares an appendable table, e.g. "time_series" with its column names.
  void define_table(const std::string& table, const std::vector<std::string>& columns);
  // Declares particle frames: `particles` rows per frame and the fields written each frame.
  void define_frames(std::size_t particles, const std::vector<FrameField>& fields);
  // Declares a group of frames with a varying number of rows (e.g. "joint_frames"): one dataset
  // per field holding the rows of every frame one after the other, and `offset`, `count` giving
  // each frame's first row and number of rows (docs/output.md, Frames of varying size).
  void define_frame_rows(const std::string& group, const std::vector<RowField>& fields);
  // Ends the declaration phase and switches the file to SWMR writing.
  void start();

  // One row, in the column order of define_table. Rows are buffered until flush().
  void append_row(const std::string& table, const std::vector<double>& row);
  // One frame: data[f] holds particles * components values for fields[f], row-major.
  void append_frame(std::int64_t step, double time, const std::vector<std::vector<double>>& data);
  // The rows of one frame of `group`; they reach the file with the next flush (append_frame
  // flushes, so call this just before it).
  void append_frame_rows(const std::string& group, std::size_t rows, const std::vector<RowValues>& data);
  // Writes buffered rows and flushes the file: everything so far survives a kill.
  void flush();
  // Rewrites the first values.size() rows of one column of a table (e.g. a value known only at
  // the end of the run); buffered rows are written first. SWMR allows rewriting existing data.
  void overwrite_column(const std::string& table, const std::string& column, const std::vector<double>& values);
  // Final flush; also run by the destructor.
  void close();

  const std::string& path() const;
  // Entries of every appendable dataset, by path, after writing the buffered rows (a checkpoint
  // keeps them: a restart cuts the file back to them).
  std::map<std::string, std::uint64_t> dataset_sizes();
  // /meta@time, when the file was created: a restart checks it goes on with the same file.
  const std::string& created() const;
  // Rows appended to a table so far (written or buffered); 0 for a table that is not defined.
  std::uint64_t rows(const std::string& table) const;
  // The column names of a table; empty for a table that is not defined.
  std::vector<std::string> columns(const std::string& table) const;
  // The entries written so far of a 1D appendable dataset (a table column, /frames/step,
  // /joint_frames/count...), as doubles; empty when there is no such dataset. For a restart that
  // must know what the file already holds (io/xdmf.cpp).
  std::vector<double> written(const std::string& dataset) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Reads /specimen from a file written by OutputFile::write_specimen. Throws InputError when the
// file or group is missing or malformed.
SpecimenData read_specimen(const std::string& path, const std::string& key = "specimen.load_from");

}  // namespace fjdem
