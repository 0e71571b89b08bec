// The XDMF file beside a run's HDF5 file (RUN.h5 -> RUN.xmf), so that ParaView opens the run
// without a plugin: a temporal collection per kind of object, each frame a grid whose arrays are
// hyperslabs of the HDF5 datasets (docs/output.md, Opening a run in ParaView).
//   particles   Polyvertex points at /frames/x with every frame field (radius, v, damage...)
//   joints      2-node Polylines between the particles of /joint_frames/pairs, coloured by state
//   cracks      points of /cracks formed up to the frame (type, step, ...)
//   ae_events   points of /ae_events finished up to the frame (magnitude, R-value, ...)
// and, in RUN_surface.xmf, the surface: triangles of the virtual-DIC points (the membrane in 3D),
// one grid per DIC field frame, with displacement and strain.
// The file is rewritten after every frame, to a temporary file renamed over the old one, so a
// reader never sees it half-written.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "io/output.hpp"

namespace fjdem {

// One output frame, as the XDMF file points into it.
struct XdmfFrame {
  std::int64_t step = 0;
  double time = 0;                                  // s
  std::uint64_t joint_offset = 0, joint_count = 0;  // rows of /joint_frames
  std::uint64_t cracks = 0;                         // rows of /cracks written by this frame
  std::uint64_t ae_events = 0;                      // rows of /ae_events written by this frame
};

// One field frame of the DIC surface: its time and its rows of /dic_frames.
struct XdmfSurfaceFrame {
  double time = 0;  // s
  std::uint64_t offset = 0, count = 0;
};

// What the HDF5 file holds, as far as the XDMF file needs it.
struct XdmfLayout {
  std::string h5_name;  // the HDF5 file, relative to the folder of the .xmf
  int dimension = 2;
  std::uint64_t particles = 0;
  std::vector<FrameField> particle_fields;  // of /frames; must hold "x"
  bool joints = false;                      // /joint_frames is written
  std::uint64_t joint_rows = 0;             // in all frames
  std::vector<std::string> crack_columns;   // of /cracks; empty: no such table
  std::uint64_t crack_rows = 0;
  std::vector<std::string> ae_columns;      // of /ae_events; empty: no such table
  std::uint64_t ae_rows = 0;
  std::vector<XdmfFrame> frames;
  // The virtual-DIC surface (coupling/, dic.enabled): the membrane's nodes in 3D with a
  // membrane, else the DIC grid, as triangles; a field frame of /dic_frames per entry.
  std::uint64_t surface_cells = 0;              // rows of /dic_cells/corners; 0: no surface
  std::uint64_t surface_rows = 0;               // rows of /dic_frames in all frames
  std::vector<XdmfSurfaceFrame> surface_frames;
};

// The XDMF document (XDMF 2: ParaView's "XDMF Reader", docs/output.md), and that of the DIC
// surface: a file of its own, RUN_surface.xmf, because the reader shows a collection only at its
// own time values, and the DIC's times are not the particle frames' times.
std::string xdmf_text(const XdmfLayout& layout);
std::string surface_xdmf_text(const XdmfLayout& layout);
// Writes them to `path` (and the surface's beside it, when there is one) through a temporary file
// and a rename.
void write_xdmf(const std::string& path, const XdmfLayout& layout);
// RUN.h5 -> RUN.xmf (the extension replaced; appended when there is none); RUN.xmf -> RUN_surface.xmf.
std::string xdmf_path(const std::string& h5_path);
std::string surface_xdmf_path(const std::string& xmf_path);

// Keeps the layout of a run being written and rewrites the XDMF file after each frame.
class XdmfRecorder {
 public:
  XdmfRecorder(const OutputFile& out, int dimension, std::uint64_t particles, std::vector<FrameField> fields,
               bool joints);
  // After out.append_frame: records the frame (and the joint rows written with it) and rewrites.
  void add_frame(const OutputFile& out, std::int64_t step, double time, std::uint64_t joint_rows);
  // After a restart: the frames the file already holds (as a restart's file is cut back to its
  // checkpoint). A frame shows the cracks and AE events begun by its step.
  void resume(const OutputFile& out);
  // Row counts of the tables as they are now (call before out.close(), then write()).
  void update(const OutputFile& out);
  void write() const;
  const XdmfLayout& layout() const { return layout_; }
  const std::string& path() const { return path_; }

 private:
  void update_surface(const OutputFile& out);  // the DIC field frames written so far
  XdmfLayout layout_;
  std::string path_;
};

}  // namespace fjdem
