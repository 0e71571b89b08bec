// The XDMF file beside a run (io/xdmf.cpp) and the frames it points into: it must be well-formed
// XML, every HDF5 dataset it names must exist with the shape and type it states, every hyperslab
// must lie inside its dataset, and what the frames show must agree with each other.
#include <hdf5.h>

#include <catch2/catch.hpp>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <numeric>
#include <sstream>

#include "tests/support.hpp"
#include "io/xdmf.hpp"

namespace {

using fjdem::testing::run_command;
using fjdem::testing::scratch;

// A minimal XML reader: elements, attributes, text, comments, the declaration and a DOCTYPE
// without internal entities. It throws on anything that is not well-formed.
struct Element {
  std::string name;
  std::map<std::string, std::string> attributes;
  std::vector<std::unique_ptr<Element>> children;
  std::string text;
  std::string attribute(const std::string& key) const {
    auto it = attributes.find(key);
    return it == attributes.end() ? std::string() : it->second;
  }
};

class XmlReader {
 public:
  explicit XmlReader(std::string text) : s_(std::move(text)) {}

  std::unique_ptr<Element> document() {
    skip_misc();
    if (!starts("<")) fail("no root element");
    auto root = element();
    skip_misc();
    if (pos_ != s_.size()) fail("content after the root element");
    return root;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error("XML not well-formed at offset " + std::to_string(pos_) + ": " + what);
  }
  bool starts(const char* token) const { return s_.compare(pos_, std::strlen(token), token) == 0; }
  void skip_space() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
  }
  void skip_past(const char* token) {
    const auto end = s_.find(token, pos_);
    if (end == std::string::npos) fail(std::string("unterminated, expected ") + token);
    pos_ = end + std::strlen(token);
  }
  // Declaration, comments and DOCTYPE between elements.
  void skip_misc() {
    for (;;) {
      skip_space();
      if (starts("<?")) skip_past("?>");
      else if (starts("<!--")) skip_past("-->");
      else if (starts("<!DOCTYPE")) skip_past(">");
      else return;
    }
  }
  std::string name() {
    const std::size_t start = pos_;
    while (pos_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_' ||
                                s_[pos_] == ':' || s_[pos_] == '-' || s_[pos_] == '.')) {
      ++pos_;
    }
    if (pos_ == start) fail("expected a name");
    return s_.substr(start, pos_ - start);
  }
  std::string decode(const std::string& raw) const {
    std::string out;
    for (std::size_t i = 0; i < raw.size(); ++i) {
      if (raw[i] == '<') fail("'<' in text or attribute value");
      if (raw[i] != '&') {
        out += raw[i];
        continue;
      }
      const auto end = raw.find(';', i);
      if (end == std::string::npos) fail("unterminated entity");
      const std::string entity = raw.substr(i + 1, end - i - 1);
      static const std::map<std::string, char> known = {
          {"amp", '&'}, {"lt", '<'}, {"gt", '>'}, {"quot", '"'}, {"apos", '\''}};
      auto it = known.find(entity);
      if (it == known.end()) fail("unknown entity &" + entity + ";");
      out += it->second;
      i = end;
    }
    return out;
  }
  std::unique_ptr<Element> element() {
    ++pos_;  // '<'
    auto e = std::make_unique<Element>();
    e->name = name();
    for (;;) {
      skip_space();
      if (starts("/>")) {
        pos_ += 2;
        return e;
      }
      if (starts(">")) {
        ++pos_;
        break;
      }
      const std::string key = name();
      skip_space();
      if (!starts("=")) fail("attribute " + key + " without a value");
      ++pos_;
      skip_space();
      if (!starts("\"") && !starts("'")) fail("attribute " + key + " value not quoted");
      const char quote = s_[pos_++];
      const auto end = s_.find(quote, pos_);
      if (end == std::string::npos) fail("unterminated attribute value");
      if (!e->attributes.emplace(key, decode(s_.substr(pos_, end - pos_))).second) {
        fail("attribute " + key + " given twice");
      }
      pos_ = end + 1;
    }
    for (;;) {
      const auto next = s_.find('<', pos_);
      if (next == std::string::npos) fail("element <" + e->name + "> not closed");
      e->text += decode(s_.substr(pos_, next - pos_));
      pos_ = next;
      if (starts("<!--")) {
        skip_past("-->");
      } else if (starts("</")) {
        pos_ += 2;
        if (name() != e->name) fail("</...> does not match <" + e->name + ">");
        skip_space();
        if (!starts(">")) fail("expected '>'");
        ++pos_;
        return e;
      } else {
        e->children.push_back(element());
      }
    }
  }

  std::string s_;
  std::size_t pos_ = 0;
};

std::vector<std::uint64_t> numbers(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::uint64_t> values;
  for (std::uint64_t v; in >> v;) values.push_back(v);
  return values;
}

std::uint64_t product(const std::vector<std::uint64_t>& dims) {
  return std::accumulate(dims.begin(), dims.end(), std::uint64_t{1}, std::multiplies<>());
}

struct Dataset {
  std::vector<std::uint64_t> dims;
  H5T_class_t type_class = H5T_NO_CLASS;
  std::size_t type_size = 0;
};

// Shape and type of a dataset; dims empty when it does not exist.
Dataset inspect(hid_t file, const std::string& path) {
  Dataset d;
  if (H5Lexists(file, path.c_str(), H5P_DEFAULT) <= 0) return d;
  const hid_t set = H5Dopen2(file, path.c_str(), H5P_DEFAULT);
  const hid_t space = H5Dget_space(set);
  const hid_t type = H5Dget_type(set);
  std::vector<hsize_t> dims(H5Sget_simple_extent_ndims(space));
  H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  d.dims.assign(dims.begin(), dims.end());
  d.type_class = H5Tget_class(type);
  d.type_size = H5Tget_size(type);
  H5Tclose(type);
  H5Sclose(space);
  H5Dclose(set);
  return d;
}

template <class T>
std::vector<T> read_all(hid_t file, const std::string& path, hid_t memory_type) {
  const Dataset d = inspect(file, path);
  std::vector<T> values(product(d.dims));
  const hid_t set = H5Dopen2(file, path.c_str(), H5P_DEFAULT);
  if (!values.empty()) H5Dread(set, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  H5Dclose(set);
  return values;
}

// Checks every HDF DataItem under `e`, and every HyperSlab around one; counts them.
struct Checker {
  hid_t file;
  std::string h5_name;
  int hdf_items = 0, slabs = 0;

  void check_hdf(const Element& item) {
    ++hdf_items;
    std::string content = item.text;
    content.erase(0, content.find_first_not_of(" \t\n"));
    content.erase(content.find_last_not_of(" \t\n") + 1);
    const auto colon = content.find(':');
    REQUIRE(colon != std::string::npos);
    CHECK(content.substr(0, colon) == h5_name);
    const std::string path = content.substr(colon + 1);
    const Dataset d = inspect(file, path);
    INFO("dataset " << path);
    REQUIRE(!d.dims.empty());
    CHECK(d.dims == numbers(item.attribute("Dimensions")));
    const std::string type = item.attribute("NumberType");
    CHECK(d.type_class == (type == "Int" ? H5T_INTEGER : H5T_FLOAT));
    CHECK(std::to_string(d.type_size) == item.attribute("Precision"));
  }

  void check_slab(const Element& slab) {
    ++slabs;
    REQUIRE(slab.children.size() == 2);
    const Element& selection = *slab.children[0];
    const Element& source = *slab.children[1];
    REQUIRE(selection.attribute("Format") == "XML");
    REQUIRE(source.attribute("Format") == "HDF");
    const auto dims = numbers(source.attribute("Dimensions"));
    const auto values = numbers(selection.text);
    REQUIRE(values.size() == 3 * dims.size());
    CHECK(numbers(selection.attribute("Dimensions")) == std::vector<std::uint64_t>{3, dims.size()});
    const std::size_t rank = dims.size();
    std::vector<std::uint64_t> count(values.begin() + 2 * rank, values.end());
    for (std::size_t k = 0; k < rank; ++k) {
      CHECK(values[rank + k] == 1);                      // stride
      CHECK(values[k] + count[k] <= dims[k]);            // start + count inside the dataset
    }
    CHECK(product(count) == product(numbers(slab.attribute("Dimensions"))));
    CHECK(slab.attribute("NumberType") == source.attribute("NumberType"));
  }

  void walk(const Element& e) {
    if (e.name == "DataItem" && e.attribute("ItemType") == "HyperSlab") check_slab(e);
    if (e.name == "DataItem" && e.attribute("Format") == "HDF") check_hdf(e);
    for (const auto& child : e.children) walk(*child);
  }
};

const Element* child(const Element& e, const std::string& name) {
  for (const auto& c : e.children)
    if (c->name == name) return c.get();
  return nullptr;
}

const Element* grid(const Element& domain, const std::string& name) {
  for (const auto& c : domain.children)
    if (c->name == "Grid" && c->attribute("Name") == name) return c.get();
  return nullptr;
}

// One small run with frames, shared by the test cases of this file (ctest runs each in its own
// process, so each runs it once).
const std::filesystem::path& small_run() {
  static const std::filesystem::path h5 = [] {
    const auto path = scratch("xdmf_run.h5");
    const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";
    // About 4000 steps with 10 frames, enough for tension cracks to start; the virtual DIC on.
    const auto result = run_command(std::string(FJDEM_BINARY) + " run " + scene +
                                    " --quiet --set output.frame_interval=400 --set loading.max_axial_strain=0.004" +
                                    " --set dic.enabled=true -o " + path.string());
    INFO(result.output);
    REQUIRE(result.code == 0);
    return path;
  }();
  return h5;
}

}  // namespace

TEST_CASE("the XDMF file of a run is well-formed and every dataset it names has the stated shape", "[xdmf]") {
  const auto h5 = small_run();
  auto xmf = h5;
  xmf.replace_extension(".xmf");
  REQUIRE(std::filesystem::exists(xmf));
  CHECK(!std::filesystem::exists(xmf.string() + ".tmp"));  // renamed into place
  std::ifstream in(xmf);
  std::stringstream text;
  text << in.rdbuf();
  CHECK_THROWS(XmlReader("<a><b></a>").document());  // the reader does reject bad nesting
  const auto root = XmlReader(text.str()).document();
  REQUIRE(root->name == "Xdmf");
  const Element* domain = child(*root, "Domain");
  REQUIRE(domain != nullptr);

  const hid_t file = H5Fopen(h5.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  REQUIRE(file >= 0);
  Checker checker{file, h5.filename().string()};
  checker.walk(*root);
  CHECK(checker.slabs == checker.hdf_items);  // every array is a frame's slice of a dataset

  // One grid per frame in each collection, at the frames' times, in order.
  const auto frame_time = read_all<double>(file, "/frames/time", H5T_NATIVE_DOUBLE);
  REQUIRE(frame_time.size() >= 3);
  for (const char* name : {"particles", "joints", "cracks"}) {
    const Element* collection = grid(*domain, name);
    INFO("collection " << name);
    REQUIRE(collection != nullptr);
    CHECK(collection->attribute("CollectionType") == "Temporal");
    REQUIRE(collection->children.size() == frame_time.size());
    for (std::size_t k = 0; k < frame_time.size(); ++k) {
      const Element* time = child(*collection->children[k], "Time");
      REQUIRE(time != nullptr);
      CHECK(std::stod(time->attribute("Value")) == Approx(frame_time[k]).epsilon(1e-15));  // printed with 17 digits
      const Element* topology = child(*collection->children[k], "Topology");
      REQUIRE(topology != nullptr);
    }
  }
  // The joints of each frame are that frame's rows of /joint_frames.
  const auto count = read_all<std::int64_t>(file, "/joint_frames/count", H5T_NATIVE_INT64);
  const Element* joints = grid(*domain, "joints");
  for (std::size_t k = 0; k < count.size(); ++k) {
    const Element* topology = child(*joints->children[k], "Topology");
    CHECK(topology->attribute("TopologyType") == "Polyline");
    CHECK(std::stoll(topology->attribute("NumberOfElements")) == count[k]);
  }
  // The last frame shows every crack of the run.
  const Element* cracks = grid(*domain, "cracks");
  const auto crack_steps = read_all<double>(file, "/cracks/step", H5T_NATIVE_DOUBLE);
  REQUIRE(!crack_steps.empty());
  CHECK(std::stoul(child(*cracks->children.back(), "Topology")->attribute("NumberOfElements")) == crack_steps.size());
  // The DIC surface, in a file of its own (the reader shows a collection only at its own times):
  // one triangle grid per field frame, at the time of its /dic row.
  CHECK(grid(*domain, "surface") == nullptr);
  std::ifstream surface_in(fjdem::surface_xdmf_path(xmf.string()));
  REQUIRE(surface_in.good());
  std::stringstream surface_text;
  surface_text << surface_in.rdbuf();
  const auto surface_root = XmlReader(surface_text.str()).document();
  Checker surface_checker{file, h5.filename().string()};
  surface_checker.walk(*surface_root);
  CHECK(surface_checker.slabs == surface_checker.hdf_items);
  const Element* surface = grid(*child(*surface_root, "Domain"), "surface");
  REQUIRE(surface != nullptr);
  const auto dic_frame = read_all<double>(file, "/dic/frame", H5T_NATIVE_DOUBLE);
  const auto dic_time = read_all<double>(file, "/dic/time", H5T_NATIVE_DOUBLE);
  const auto cells = read_all<std::int64_t>(file, "/dic_cells/count", H5T_NATIVE_INT64);
  std::vector<double> field_times;
  for (std::size_t r = 0; r < dic_frame.size(); ++r)
    if (dic_frame[r] >= 0) field_times.push_back(dic_time[r]);
  REQUIRE(field_times.size() >= 3);
  REQUIRE(surface->children.size() == field_times.size());
  for (std::size_t k = 0; k < field_times.size(); ++k) {
    CHECK(std::stod(child(*surface->children[k], "Time")->attribute("Value")) == Approx(field_times[k]).epsilon(1e-15));
    const Element* topology = child(*surface->children[k], "Topology");
    CHECK(topology->attribute("TopologyType") == "Triangle");
    CHECK(std::stoll(topology->attribute("NumberOfElements")) == cells.at(0));
  }
  H5Fclose(file);
}

TEST_CASE("a particle's damage is the share of its installed bonded elements that have broken", "[xdmf]") {
  const auto h5 = small_run();
  const hid_t file = H5Fopen(h5.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  REQUIRE(file >= 0);
  const auto x = inspect(file, "/frames/damage");
  REQUIRE(x.dims.size() == 2);
  const std::size_t frames = x.dims[0], n = x.dims[1];
  const auto damage = read_all<double>(file, "/frames/damage", H5T_NATIVE_DOUBLE);
  const auto offset = read_all<std::int64_t>(file, "/joint_frames/offset", H5T_NATIVE_INT64);
  const auto count = read_all<std::int64_t>(file, "/joint_frames/count", H5T_NATIVE_INT64);
  const auto pairs = read_all<std::int64_t>(file, "/joint_frames/pairs", H5T_NATIVE_INT64);
  const auto state = read_all<std::int64_t>(file, "/joint_frames/state", H5T_NATIVE_INT64);
  const auto bonded = read_all<std::int64_t>(file, "/joint_frames/bonded_elements", H5T_NATIVE_INT64);
  H5Fclose(file);
  REQUIRE(offset.size() == frames);
  REQUIRE(count.size() == frames);

  // Per particle, the bonded elements over its joints in frame k, from the joint rows alone.
  auto bonds_in_frame = [&](std::size_t k) {
    std::vector<long> per_particle(n, 0);
    for (std::int64_t r = offset[k]; r < offset[k] + count[k]; ++r) {
      per_particle[pairs[2 * r]] += bonded[r];
      per_particle[pairs[2 * r + 1]] += bonded[r];
    }
    return per_particle;
  };
  const auto installed = bonds_in_frame(0);  // the first frame is written before any step
  for (std::size_t i = 0; i < n; ++i) CHECK(damage[i] == 0.0);

  const std::size_t last = frames - 1;
  const auto intact = bonds_in_frame(last);
  double most = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double expected = installed[i] > 0 ? 1.0 - static_cast<double>(intact[i]) / installed[i] : 0.0;
    CHECK(damage[last * n + i] == Approx(expected).margin(1e-15));  // the same division
    most = std::max(most, damage[last * n + i]);
  }
  CHECK(most > 0.0);  // the run breaks bonds

  // States follow the bonded elements: intact joints keep them all (8, the 2D default), broken
  // ones none; partly broken ones lie between; unbonded ones never had any.
  bool saw_damaged = false;
  for (std::size_t r = 0; r < state.size(); ++r) {
    switch (state[r]) {
      case 0: CHECK(bonded[r] == 0); break;
      case 1: CHECK(bonded[r] == 8); break;
      case 2: CHECK((bonded[r] > 0 && bonded[r] < 8)); saw_damaged = true; break;
      case 3: CHECK(bonded[r] == 0); saw_damaged = true; break;
      default: FAIL("unknown joint state " << state[r]);
    }
  }
  CHECK(saw_damaged);
}
