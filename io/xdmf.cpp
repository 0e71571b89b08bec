// XDMF 2 description of a run's HDF5 file for ParaView (docs/output.md, Opening a run in ParaView).
#include "io/xdmf.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/errors.hpp"

namespace fjdem {
namespace {

using Dims = std::vector<std::uint64_t>;

std::string join_dims(const Dims& dims) {
  std::string text;
  for (auto d : dims) text += (text.empty() ? "" : " ") + std::to_string(d);
  return text;
}

std::string number(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%.17g", value);
  return text;
}

// Names in attributes: the names fjdem gives are plain, but a table column may be anything.
std::string escaped(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// The block [start, start + count) of an HDF5 dataset of shape `dims`: a HyperSlab DataItem
// whose first child holds start, stride and count and whose second is the whole dataset. Its
// own shape is `count`, less a leading 1 (one frame of a (frames, n, ...) dataset is (n, ...)).
std::string slab(const XdmfLayout& layout, const std::string& dataset, const Dims& dims, bool integer,
                 const Dims& start, const Dims& count, const std::string& indent) {
  Dims shape(count);
  if (shape.size() > 1 && shape.front() == 1) shape.erase(shape.begin());
  const std::string type = integer ? "NumberType=\"Int\" Precision=\"8\"" : "NumberType=\"Float\" Precision=\"8\"";
  std::ostringstream o;
  o << indent << "<DataItem ItemType=\"HyperSlab\" Dimensions=\"" << join_dims(shape) << "\" " << type
    << ">\n";
  o << indent << "  <DataItem Dimensions=\"3 " << dims.size() << "\" NumberType=\"Int\" Format=\"XML\">"
    << join_dims(start) << "  " << join_dims(Dims(dims.size(), 1)) << "  " << join_dims(count) << "</DataItem>\n";
  o << indent << "  <DataItem Dimensions=\"" << join_dims(dims) << "\" " << type << " Format=\"HDF\">"
    << escaped(layout.h5_name) << ":" << escaped(dataset) << "</DataItem>\n";
  o << indent << "</DataItem>\n";
  return o.str();
}

std::string attribute_type(int components, int dimension) {
  if (components == 1) return "Scalar";
  if (components == dimension || components == 3) return "Vector";
  return "Matrix";
}

// Positions of the particles in frame k (2D: GeometryType XY, ParaView sets z = 0).
std::string particle_geometry(const XdmfLayout& layout, std::size_t k, const std::string& indent) {
  const std::uint64_t frames = layout.frames.size(), n = layout.particles, dim = layout.dimension;
  std::ostringstream o;
  o << indent << "<Geometry GeometryType=\"" << (dim == 2 ? "XY" : "XYZ") << "\">\n";
  o << slab(layout, "/frames/x", {frames, n, dim}, false, {k, 0, 0}, {1, n, dim}, indent + "  ");
  o << indent << "</Geometry>\n";
  return o.str();
}

std::string time_of(const XdmfFrame& frame, const std::string& indent) {
  return indent + "<Time Value=\"" + number(frame.time) + "\"/>\n";
}

std::string particle_grid(const XdmfLayout& layout, std::size_t k, const std::string& indent) {
  const std::uint64_t frames = layout.frames.size(), n = layout.particles;
  std::ostringstream o;
  o << indent << "<Grid Name=\"particles\" GridType=\"Uniform\">\n";
  const std::string in = indent + "  ";
  o << time_of(layout.frames[k], in);
  o << in << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\" NodesPerElement=\"1\"/>\n";
  o << particle_geometry(layout, k, in);
  for (const auto& field : layout.particle_fields) {
    if (field.name == "x") continue;
    const std::uint64_t c = static_cast<std::uint64_t>(field.components);
    const Dims dims = c == 1 ? Dims{frames, n} : Dims{frames, n, c};
    const Dims start = c == 1 ? Dims{k, 0} : Dims{k, 0, 0};
    const Dims count = c == 1 ? Dims{1, n} : Dims{1, n, c};
    o << in << "<Attribute Name=\"" << escaped(field.name) << "\" AttributeType=\""
      << attribute_type(field.components, layout.dimension) << "\" Center=\"Node\">\n";
    o << slab(layout, "/frames/" + field.name, dims, false, start, count, in + "  ");
    o << in << "</Attribute>\n";
  }
  o << indent << "</Grid>\n";
  return o.str();
}

// The joints of frame k as lines between particle centres; the line cells carry the joint fields.
std::string joint_grid(const XdmfLayout& layout, std::size_t k, const std::string& indent) {
  const XdmfFrame& f = layout.frames[k];
  const std::uint64_t rows = layout.joint_rows;
  std::ostringstream o;
  o << indent << "<Grid Name=\"joints\" GridType=\"Uniform\">\n";
  const std::string in = indent + "  ";
  o << time_of(f, in);
  o << in << "<Topology TopologyType=\"Polyline\" NodesPerElement=\"2\" NumberOfElements=\"" << f.joint_count
    << "\">\n";
  o << slab(layout, "/joint_frames/pairs", {rows, 2}, true, {f.joint_offset, 0}, {f.joint_count, 2}, in + "  ");
  o << in << "</Topology>\n";
  o << particle_geometry(layout, k, in);
  for (const char* name : {"state", "bonded_elements", "normal_force", "shear_force"}) {
    const bool integer = std::string(name) == "state" || std::string(name) == "bonded_elements";
    o << in << "<Attribute Name=\"" << name << "\" AttributeType=\"Scalar\" Center=\"Cell\">\n";
    o << slab(layout, std::string("/joint_frames/") + name, {rows}, integer, {f.joint_offset}, {f.joint_count},
              in + "  ");
    o << in << "</Attribute>\n";
  }
  o << indent << "</Grid>\n";
  return o.str();
}

bool has_position(const std::vector<std::string>& columns) {
  for (const char* axis : {"x", "y", "z"})
    if (std::find(columns.begin(), columns.end(), axis) == columns.end()) return false;
  return true;
}

// The first `count` rows of a table with columns x, y, z, as points; every other column is a
// point attribute.
std::string table_points(const XdmfLayout& layout, const std::string& table, const std::vector<std::string>& columns,
                         std::uint64_t rows, const XdmfFrame& f, std::uint64_t count, const std::string& indent) {
  std::ostringstream o;
  o << indent << "<Grid Name=\"" << table << "\" GridType=\"Uniform\">\n";
  const std::string in = indent + "  ";
  o << time_of(f, in);
  o << in << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << count << "\" NodesPerElement=\"1\"/>\n";
  o << in << "<Geometry GeometryType=\"X_Y_Z\">\n";
  for (const char* axis : {"x", "y", "z"})
    o << slab(layout, "/" + table + "/" + axis, {rows}, false, {0}, {count}, in + "  ");
  o << in << "</Geometry>\n";
  for (const auto& column : columns) {
    if (column == "x" || column == "y" || column == "z") continue;
    o << in << "<Attribute Name=\"" << escaped(column) << "\" AttributeType=\"Scalar\" Center=\"Node\">\n";
    o << slab(layout, "/" + table + "/" + column, {rows}, false, {0}, {count}, in + "  ");
    o << in << "</Attribute>\n";
  }
  o << indent << "</Grid>\n";
  return o.str();
}

// A temporal collection with one grid per frame made by `grid`.
template <class Grid>
std::string collection(const XdmfLayout& layout, const std::string& name, Grid grid) {
  std::ostringstream o;
  o << "    <Grid Name=\"" << name << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < layout.frames.size(); ++k) o << grid(k, std::string("      "));
  o << "    </Grid>\n";
  return o.str();
}

// The DIC surface of field frame k: triangles over that frame's points, which carry the
// displacement since the start of loading and the surface strain (docs/output.md, /dic_frames).
std::string surface_grid(const XdmfLayout& layout, std::size_t k, const std::string& indent) {
  const XdmfSurfaceFrame& f = layout.surface_frames[k];
  const std::uint64_t rows = layout.surface_rows, cells = layout.surface_cells, dim = layout.dimension;
  std::ostringstream o;
  o << indent << "<Grid Name=\"surface\" GridType=\"Uniform\">\n";
  const std::string in = indent + "  ";
  o << in << "<Time Value=\"" << number(f.time) << "\"/>\n";
  o << in << "<Topology TopologyType=\"Triangle\" NumberOfElements=\"" << cells << "\">\n";
  o << slab(layout, "/dic_cells/corners", {cells, 3}, true, {0, 0}, {cells, 3}, in + "  ");
  o << in << "</Topology>\n";
  o << in << "<Geometry GeometryType=\"" << (dim == 2 ? "XY" : "XYZ") << "\">\n";
  o << slab(layout, "/dic_frames/x", {rows, dim}, false, {f.offset, 0}, {f.count, dim}, in + "  ");
  o << in << "</Geometry>\n";
  const std::pair<const char*, std::uint64_t> fields[] = {{"u", dim}, {"u_horizontal", 1}, {"strain", 3}, {"scalar", 1}};
  for (const auto& [name, c] : fields) {
    const Dims dims = c == 1 ? Dims{rows} : Dims{rows, c};
    const Dims start = c == 1 ? Dims{f.offset} : Dims{f.offset, 0};
    const Dims count = c == 1 ? Dims{f.count} : Dims{f.count, c};
    // strain holds E11, E22, E12 of the surface frame: three components, not a vector of space.
    o << in << "<Attribute Name=\"" << name << "\" AttributeType=\""
      << (c == 1 ? "Scalar" : std::string(name) == "u" ? "Vector" : "Matrix") << "\" Center=\"Node\">\n";
    o << slab(layout, std::string("/dic_frames/") + name, dims, false, start, count, in + "  ");
    o << in << "</Attribute>\n";
  }
  o << indent << "</Grid>\n";
  return o.str();
}

std::string surface_collection(const XdmfLayout& layout) {
  if (layout.surface_cells == 0 || layout.surface_frames.empty()) return "";
  std::ostringstream o;
  o << "    <Grid Name=\"surface\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < layout.surface_frames.size(); ++k) o << surface_grid(layout, k, "      ");
  o << "    </Grid>\n";
  return o.str();
}

std::string document_start(const XdmfLayout& layout) {
  std::ostringstream o;
  o << "<?xml version=\"1.0\" ?>\n";
  o << "<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n";
  o << "<!-- fjdem run " << escaped(layout.h5_name) << ": open this file in ParaView (docs/output.md) -->\n";
  o << "<Xdmf Version=\"2.0\">\n  <Domain>\n";
  return o.str();
}

void write_atomically(const std::string& path, const std::string& text) {
  const std::string temporary = path + ".tmp";
  {
    std::ofstream file(temporary, std::ios::trunc);
    file << text;
    file.close();
    if (!file) throw RuntimeError("cannot write the XDMF file \"" + temporary + "\"");
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) throw RuntimeError("cannot rename \"" + temporary + "\" to \"" + path + "\": " + error.message());
}

}  // namespace

std::string xdmf_text(const XdmfLayout& layout) {
  std::ostringstream o;
  o << document_start(layout);
  if (!layout.frames.empty()) {
    o << collection(layout, "particles", [&](std::size_t k, const std::string& in) { return particle_grid(layout, k, in); });
    if (layout.joints) {
      o << collection(layout, "joints", [&](std::size_t k, const std::string& in) { return joint_grid(layout, k, in); });
    }
    if (has_position(layout.crack_columns)) {
      o << collection(layout, "cracks", [&](std::size_t k, const std::string& in) {
        const auto& f = layout.frames[k];
        return table_points(layout, "cracks", layout.crack_columns, layout.crack_rows, f, f.cracks, in);
      });
    }
    if (has_position(layout.ae_columns)) {
      o << collection(layout, "ae_events", [&](std::size_t k, const std::string& in) {
        const auto& f = layout.frames[k];
        return table_points(layout, "ae_events", layout.ae_columns, layout.ae_rows, f, f.ae_events, in);
      });
    }
  }
  o << "  </Domain>\n</Xdmf>\n";
  return o.str();
}

std::string surface_xdmf_text(const XdmfLayout& layout) {
  return document_start(layout) + surface_collection(layout) + "  </Domain>\n</Xdmf>\n";
}

void write_xdmf(const std::string& path, const XdmfLayout& layout) {
  write_atomically(path, xdmf_text(layout));
  if (layout.surface_cells > 0 && !layout.surface_frames.empty())
    write_atomically(surface_xdmf_path(path), surface_xdmf_text(layout));
}

std::string xdmf_path(const std::string& h5_path) {
  return std::filesystem::path(h5_path).replace_extension(".xmf").string();
}

std::string surface_xdmf_path(const std::string& xmf_path) {
  std::filesystem::path path(xmf_path);
  return (path.parent_path() / (path.stem().string() + "_surface.xmf")).string();
}

XdmfRecorder::XdmfRecorder(const OutputFile& out, int dimension, std::uint64_t particles,
                           std::vector<FrameField> fields, bool joints)
    : path_(xdmf_path(out.path())) {
  layout_.h5_name = std::filesystem::path(out.path()).filename().string();
  layout_.dimension = dimension;
  layout_.particles = particles;
  layout_.particle_fields = std::move(fields);
  layout_.joints = joints;
  update(out);
}

void XdmfRecorder::update(const OutputFile& out) {
  layout_.crack_columns = out.columns("cracks");
  layout_.crack_rows = out.rows("cracks");
  layout_.ae_columns = out.columns("ae_events");
  layout_.ae_rows = out.rows("ae_events");
  update_surface(out);
}

void XdmfRecorder::update_surface(const OutputFile& out) {
  if (out.columns("dic").empty()) return;  // no virtual DIC in this run
  const auto cells = out.written("/dic_cells/count");
  const auto offsets = out.written("/dic_frames/offset"), counts = out.written("/dic_frames/count");
  const auto times = out.written("/dic/time"), frames = out.written("/dic/frame");
  layout_.surface_cells = cells.empty() ? 0 : static_cast<std::uint64_t>(cells.front());
  layout_.surface_frames.clear();
  layout_.surface_rows = 0;
  // Frame k of /dic_frames belongs to the /dic row whose `frame` is k.
  for (std::size_t r = 0; r < std::min(times.size(), frames.size()); ++r) {
    const std::size_t k = static_cast<std::size_t>(frames[r]);
    if (frames[r] < 0 || k >= offsets.size() || k >= counts.size()) continue;
    XdmfSurfaceFrame f;
    f.time = times[r];
    f.offset = static_cast<std::uint64_t>(offsets[k]);
    f.count = static_cast<std::uint64_t>(counts[k]);
    layout_.surface_rows = std::max(layout_.surface_rows, f.offset + f.count);
    layout_.surface_frames.push_back(f);
  }
}

void XdmfRecorder::add_frame(const OutputFile& out, std::int64_t step, double time, std::uint64_t joint_rows) {
  update(out);
  XdmfFrame f;
  f.step = step;
  f.time = time;
  f.joint_offset = layout_.joint_rows;
  f.joint_count = joint_rows;
  f.cracks = layout_.crack_rows;
  f.ae_events = layout_.ae_rows;
  layout_.joint_rows += joint_rows;
  layout_.frames.push_back(f);
  write();
}

void XdmfRecorder::resume(const OutputFile& out) {
  update(out);
  const auto steps = out.written("/frames/step");
  const auto times = out.written("/frames/time");
  const auto offsets = out.written("/joint_frames/offset");
  const auto counts = out.written("/joint_frames/count");
  // The rows of /cracks and /ae_events each frame showed when it was written.
  const auto crack_rows = out.written("/frame_rows/cracks");
  const auto ae_rows = out.written("/frame_rows/ae_events");
  layout_.frames.clear();
  layout_.joint_rows = 0;
  for (std::size_t k = 0; k < std::min({steps.size(), times.size(), crack_rows.size(), ae_rows.size()}); ++k) {
    XdmfFrame f;
    f.step = static_cast<std::int64_t>(steps[k]);
    f.time = times[k];
    if (layout_.joints && k < offsets.size() && k < counts.size()) {
      f.joint_offset = static_cast<std::uint64_t>(offsets[k]);
      f.joint_count = static_cast<std::uint64_t>(counts[k]);
      layout_.joint_rows = f.joint_offset + f.joint_count;
    }
    f.cracks = std::min(static_cast<std::uint64_t>(crack_rows[k]), layout_.crack_rows);
    f.ae_events = std::min(static_cast<std::uint64_t>(ae_rows[k]), layout_.ae_rows);
    layout_.frames.push_back(f);
  }
}

void XdmfRecorder::write() const { write_xdmf(path_, layout_); }

}  // namespace fjdem
