// The scene parser. One table of keys, kKeys, drives reading, checking and resolved_parameters,
// so a key, its range and its unit are written once (docs/scene.md copies the table).
#include "io/scene.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <variant>

#include <toml++/toml.h>

#include "core/errors.hpp"
#include "io/text.hpp"

namespace fjdem {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMinRadiiAcross = 10.0;  // smallest specimen size, in mean radii
constexpr double kPi = 3.14159265358979323846;

// Where a key's value lives in a Scene; the alternative says the key's type.
using Field = std::variant<double*, int*, std::uint64_t*, bool*, std::string*,
                           std::array<double, 3>*>;

// The allowed interval of a number key.
struct Range {
  double lo = -kInf;
  double hi = kInf;
  bool lo_open = false;
  bool hi_open = false;

  bool contains(double v) const {
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
};

constexpr Range any_number() { return {}; }
constexpr Range above(double lo) { return {lo, kInf, true, false}; }
constexpr Range at_least(double lo) { return {lo, kInf, false, false}; }
constexpr Range open(double lo, double hi) { return {lo, hi, true, true}; }
constexpr Range open_closed(double lo, double hi) { return {lo, hi, true, false}; }
constexpr Range closed_open(double lo, double hi) { return {lo, hi, false, true}; }
constexpr Range closed(double lo, double hi) { return {lo, hi, false, false}; }

struct Key {
  const char* name;  // "section.key", the same path as in Scene
  Field (*field)(Scene&);
  Range range = {};          // number keys
  const char* unit = "";     // number keys
  const char* choices = "";  // string keys: "a|b|c", or "" for any string
  bool non_empty = false;    // string keys
};

// FJDEM_KEY(material.density) gives the name "material.density" and &scene.material.density.
#define FJDEM_KEY(path) #path, [](Scene& s) -> Field { return &s.path; }

const Key kKeys[] = {
    {FJDEM_KEY(title)},
    {FJDEM_KEY(dimension), closed(2, 3)},
    {FJDEM_KEY(seed), at_least(0)},

    {FJDEM_KEY(specimen.shape), {}, "", "rectangle|cylinder|prism"},
    {FJDEM_KEY(specimen.width), above(0), "m"},
    {FJDEM_KEY(specimen.depth), above(0), "m"},
    {FJDEM_KEY(specimen.height), above(0), "m"},
    {FJDEM_KEY(specimen.mean_radius), above(0), "m"},
    {FJDEM_KEY(specimen.radius_ratio), at_least(1)},
    {FJDEM_KEY(specimen.porosity), open(0, 1)},
    {FJDEM_KEY(specimen.initial_radius_scale), open_closed(0, 1)},
    {FJDEM_KEY(specimen.expansion_steps), at_least(1)},
    {FJDEM_KEY(specimen.max_relax_steps), at_least(0)},
    {FJDEM_KEY(specimen.relax_force_ratio), above(0)},
    {FJDEM_KEY(specimen.locked_in_stress), at_least(0), "Pa"},
    {FJDEM_KEY(specimen.packing_modulus), at_least(0), "Pa"},
    {FJDEM_KEY(specimen.remove_floaters)},
    {FJDEM_KEY(specimen.load_from)},

    {FJDEM_KEY(material.density), above(0), "kg/m^3"},
    {FJDEM_KEY(material.effective_modulus), above(0), "Pa"},
    {FJDEM_KEY(material.stiffness_ratio), above(0)},
    {FJDEM_KEY(material.friction), at_least(0)},
    {FJDEM_KEY(material.radius_multiplier), open_closed(0, 1)},

    {FJDEM_KEY(flat_joint.enabled)},
    {FJDEM_KEY(flat_joint.elements), closed(1, 32)},
    {FJDEM_KEY(flat_joint.rings), closed(1, 8)},
    {FJDEM_KEY(flat_joint.sectors), closed(1, 32)},
    {FJDEM_KEY(flat_joint.tensile_strength), at_least(0), "Pa"},
    {FJDEM_KEY(flat_joint.cohesion), at_least(0), "Pa"},
    {FJDEM_KEY(flat_joint.friction_angle), closed_open(0, 90), "degrees"},
    {FJDEM_KEY(flat_joint.bonded_fraction), closed(0, 1)},
    {FJDEM_KEY(flat_joint.gap), at_least(0), "m"},
    {FJDEM_KEY(flat_joint.unbonded), {}, "", "gapped|slit"},
    {FJDEM_KEY(flat_joint.bonding), {}, "", "joint|element"},
    {FJDEM_KEY(flat_joint.installation_gap), open(0, 1)},
    {FJDEM_KEY(flat_joint.twist)},

    {FJDEM_KEY(damping.local), closed_open(0, 1)},
    {FJDEM_KEY(damping.viscous), closed(0, 1)},

    {FJDEM_KEY(time.safety), open_closed(0, 1)},
    {FJDEM_KEY(time.dt), at_least(0), "s"},
    {FJDEM_KEY(time.force_dt)},
    {FJDEM_KEY(time.gravity), any_number(), "m/s^2"},

    {FJDEM_KEY(walls.platen_friction), at_least(0)},
    {FJDEM_KEY(walls.lateral_friction), at_least(0)},

    {FJDEM_KEY(loading.mode), {}, "", "none|uniaxial|triaxial|brazilian"},
    {FJDEM_KEY(loading.confining_stress), at_least(0), "Pa"},
    {FJDEM_KEY(loading.platen_speed), above(0), "m/s"},
    {FJDEM_KEY(loading.platen_control), {}, "", "constant|adaptive"},
    {FJDEM_KEY(loading.min_platen_speed), above(0), "m/s"},
    {FJDEM_KEY(loading.target_crack_rate), above(0)},
    {FJDEM_KEY(loading.max_axial_strain), open(0, 1)},
    {FJDEM_KEY(loading.stop_fraction), open(0, 1)},
    {FJDEM_KEY(loading.confinement_tolerance), open(0, 1)},
    {FJDEM_KEY(loading.max_confinement_steps), at_least(0)},
    {FJDEM_KEY(loading.servo_gain), open_closed(0, 1)},
    {FJDEM_KEY(loading.quasi_static_limit), above(0)},
    {FJDEM_KEY(loading.lateral), {}, "", "servo|membrane"},
    {FJDEM_KEY(loading.compaction_strain), closed_open(0, 1)},

    {FJDEM_KEY(output.file), {}, "", "", true},
    {FJDEM_KEY(output.sample_interval), at_least(1)},
    {FJDEM_KEY(output.frame_interval), at_least(0)},
    {FJDEM_KEY(output.progress_interval), above(0), "s"},

    {FJDEM_KEY(checkpoint.interval_steps), at_least(0), "steps"},
    {FJDEM_KEY(checkpoint.interval_minutes), at_least(0), "min"},
    {FJDEM_KEY(checkpoint.file)},

    {FJDEM_KEY(faults.check_interval), at_least(1), "steps"},
    {FJDEM_KEY(faults.kinetic_energy_factor), above(1)},
    {FJDEM_KEY(faults.energy_error_limit), at_least(0)},

    {FJDEM_KEY(membrane.enabled)},
    {FJDEM_KEY(membrane.thickness), above(0), "m"},
    {FJDEM_KEY(membrane.modulus), above(0), "Pa"},
    {FJDEM_KEY(membrane.poisson), open(-1, 0.5)},
    {FJDEM_KEY(membrane.density), above(0), "kg/m^3"},
    {FJDEM_KEY(membrane.edge_length), at_least(0), "m"},
    {FJDEM_KEY(membrane.damping), closed_open(0, 1)},
    {FJDEM_KEY(membrane.coupling_interval), at_least(1), "steps"},
    {FJDEM_KEY(membrane.contact_stiffness), at_least(0), "N/m"},

    {FJDEM_KEY(dic.enabled)},
    {FJDEM_KEY(dic.scalar), {}, "", "axial|hoop|lateral|max_shear|equivalent"},
    {FJDEM_KEY(dic.spacing), at_least(0), "m"},
    {FJDEM_KEY(dic.window), at_least(0), "m"},
    {FJDEM_KEY(dic.interval), at_least(0), "steps"},
    {FJDEM_KEY(dic.field_interval), at_least(1), "evaluations"},

    {FJDEM_KEY(fabric.enabled)},
    {FJDEM_KEY(fabric.interval), at_least(1), "samples"},
    {FJDEM_KEY(fabric.rose_bins), closed(4, 360), "bins"},

    {FJDEM_KEY(acoustic_emission.enabled)},
    {FJDEM_KEY(acoustic_emission.merge_radius_factor), above(0)},
    {FJDEM_KEY(acoustic_emission.duration), {}, "", "steps|s_wave"},
    {FJDEM_KEY(acoustic_emission.duration_steps), at_least(1)},
    {FJDEM_KEY(acoustic_emission.event_capacity), closed(1, 1 << 20)},
    {FJDEM_KEY(acoustic_emission.tensile_threshold), closed(0, 100)},
    {FJDEM_KEY(acoustic_emission.compressive_threshold), closed(-100, 0)},
    {FJDEM_KEY(acoustic_emission.magnitude_bin), above(0)},
    {FJDEM_KEY(acoustic_emission.window_events), at_least(10)},
};

#undef FJDEM_KEY

const Key& key_named(const std::string& name) {
  for (const Key& key : kKeys)
    if (name == key.name) return key;
  throw std::logic_error("scene: no key " + name);
}

// The section of "material.density" is "material"; a top-level key has none.
std::string section_of(const std::string& name) {
  auto dot = name.find('.');
  return dot == std::string::npos ? std::string() : name.substr(0, dot);
}

Field field_of(const Key& key) {
  static Scene layout;  // only the alternative is used, never the pointer
  return key.field(layout);
}

// ---- Values as text, in TOML syntax -------------------------------------------------------

std::string format_vector(const double* v, std::size_t n) {
  std::string out = "[";
  for (std::size_t i = 0; i < n; ++i) out += (i ? ", " : "") + toml_real(v[i], kPlainDigits);
  return out + "]";
}

// A key's value in a scene.
std::string value_text(const Key& key, Scene& scene) {
  struct Format {
    int dimension;
    std::string operator()(double* v) const { return toml_real(*v, kPlainDigits); }
    std::string operator()(int* v) const { return std::to_string(*v); }
    std::string operator()(std::uint64_t* v) const { return std::to_string(*v); }
    std::string operator()(bool* v) const { return *v ? "true" : "false"; }
    std::string operator()(std::string* v) const { return toml_string(*v); }
    std::string operator()(std::array<double, 3>* v) const {
      return format_vector(v->data(), dimension == 3 ? 3 : 2);
    }
  };
  return std::visit(Format{scene.dimension}, key.field(scene));
}

// ---- What is allowed -----------------------------------------------------------------------

std::string range_text(const Range& r) {
  auto num = [](double v) { return shortest_real(v, kPlainDigits); };
  if (r.lo == -kInf && r.hi == kInf) return "";
  if (r.hi == kInf) return (r.lo_open ? "> " : ">= ") + num(r.lo);
  if (r.lo == -kInf) return (r.hi_open ? "< " : "<= ") + num(r.hi);
  return std::string("in ") + (r.lo_open ? "(" : "[") + num(r.lo) + ", " + num(r.hi) +
         (r.hi_open ? ")" : "]");
}

// "a number > 0 (kg/m^3)", "an integer >= 1", "one of none|uniaxial|triaxial", ...
std::string allowed_text(const Key& key) {
  std::string range = range_text(key.range);
  std::string unit = *key.unit ? std::string(" (") + key.unit + ")" : "";
  struct Describe {
    const Key& key;
    const std::string& range;
    const std::string& unit;
    std::string with_range(const char* what) const {
      return what + (range.empty() ? "" : " " + range) + unit;
    }
    std::string operator()(double*) const { return with_range("a number"); }
    std::string operator()(int*) const { return with_range("an integer"); }
    std::string operator()(std::uint64_t*) const { return with_range("an integer"); }
    std::string operator()(bool*) const { return "true or false"; }
    std::string operator()(std::string*) const {
      if (*key.choices) return std::string("one of ") + key.choices;
      return key.non_empty ? "a non-empty string" : "a string";
    }
    std::string operator()(std::array<double, 3>*) const {
      return "an array of 2 or 3 numbers" + unit;
    }
  };
  return std::visit(Describe{key, range, unit}, field_of(key));
}

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (std::size_t end; (end = text.find(separator, start)) != std::string::npos; start = end + 1)
    parts.push_back(text.substr(start, end - start));
  parts.push_back(text.substr(start));
  return parts;
}

// ---- Reading -------------------------------------------------------------------------------

std::vector<std::string> top_level_keys() {
  std::vector<std::string> names;
  for (const Key& key : kKeys)
    if (section_of(key.name).empty()) names.push_back(key.name);
  return names;
}

std::vector<std::string> sections() {
  std::vector<std::string> names;
  for (const Key& key : kKeys) {
    std::string section = section_of(key.name);
    if (!section.empty() && (names.empty() || names.back() != section)) names.push_back(section);
  }
  return names;
}

std::vector<std::string> keys_of(const std::string& section) {
  std::vector<std::string> names;
  for (const Key& key : kKeys)
    if (section_of(key.name) == section) names.push_back(key.name + section.size() + 1);
  return names;
}

struct Reader {
  std::string source_name;
  toml::table root;
  std::map<std::string, std::string> override_source;  // paths written or created by an override -> its source
  std::size_t gravity_length = 0;                      // as given; 0 when not given

  // The override that wrote a path, or a table above it that an override created; "" for none.
  std::string override_of(const std::string& path) const {
    for (auto dot = path.find('.'); dot != std::string::npos; dot = path.find('.', dot + 1)) {
      auto it = override_source.find(path.substr(0, dot));
      if (it != override_source.end()) return it->second;
    }
    auto it = override_source.find(path);
    return it == override_source.end() ? std::string() : it->second;
  }

  // "scene.toml:12", "--set" or "--series".
  std::string where(const std::string& path, const toml::node& node) const {
    const std::string source = override_of(path);
    return source.empty() ? source_line(source_name, node) : source;
  }

  [[noreturn]] void fail(const std::string& path, const toml::node& node,
                         const std::string& message) const {
    throw InputError(value_message(where(path, node), key_text(path), node_text(node, ValueStyle::kToml), message));
  }

  [[noreturn]] void reject(const Key& key, const toml::node& node) const {
    fail(key.name, node, "must be " + allowed_text(key));
  }

  void read(const Key& key, const toml::node& node, double& out) const {
    std::optional<double> v = finite_number(node);
    if (!v || !key.range.contains(*v)) reject(key, node);
    out = *v;
  }

  void read(const Key& key, const toml::node& node, int& out) const {
    auto* i = node.as_integer();
    if (!i || !key.range.contains(static_cast<double>(i->get()))) reject(key, node);
    if (i->get() > INT_MAX || i->get() < INT_MIN)
      fail(key.name, node, "must be " + allowed_text(key) + " and at most " +
                               std::to_string(INT_MAX));
    out = static_cast<int>(i->get());
  }

  void read(const Key& key, const toml::node& node, std::uint64_t& out) const {
    auto* i = node.as_integer();
    if (!i || !key.range.contains(static_cast<double>(i->get()))) reject(key, node);
    out = static_cast<std::uint64_t>(i->get());
  }

  void read(const Key& key, const toml::node& node, bool& out) const {
    auto* b = node.as_boolean();
    if (!b) reject(key, node);
    out = b->get();
  }

  void read(const Key& key, const toml::node& node, std::string& out) const {
    auto* s = node.as_string();
    if (!s || (*key.choices && !contains(split(key.choices, '|'), s->get())) ||
        (key.non_empty && s->get().empty()))
      reject(key, node);
    out = s->get();
  }

  void read(const Key& key, const toml::node& node, std::array<double, 3>& out) {
    auto* a = node.as_array();
    if (!a || a->size() < 2 || a->size() > 3) reject(key, node);
    std::array<double, 3> v{0.0, 0.0, 0.0};
    for (std::size_t i = 0; i < a->size(); ++i) {
      std::optional<double> component = finite_number(*a->get(i));
      if (!component || !key.range.contains(*component)) reject(key, node);
      v[i] = *component;
    }
    out = v;
    gravity_length = a->size();
  }

  // Unknown tables and keys, and sections that are not tables.
  void check_names() const {
    const std::vector<std::string> top = top_level_keys(), tables = sections();
    const std::string allowed = joined(top) + ", " + joined(tables, "[", "]");
    for (auto&& [name_key, node] : root) {
      std::string name(name_key.str());
      if (contains(top, name)) continue;
      if (!contains(tables, name)) {
        if (node.is_table())
          throw InputError(where(name, node) + ": [" + key_text(name) + "]: unknown table; allowed: " + allowed);
        fail(name, node, unknown_key_message("", allowed));
      }
      if (!node.is_table()) fail(name, node, "must be a table [" + name + "]");
      const std::vector<std::string> members = keys_of(name);
      for (auto&& [member_key, member] : *node.as_table()) {
        std::string member_name(member_key.str());
        if (!contains(members, member_name))
          fail(name + "." + member_name, member, unknown_key_message(name, joined(members)));
      }
    }
  }

  void read_keys(Scene& scene) {
    for (const Key& key : kKeys) {
      const toml::node* node = root.at_path(key.name).node();
      if (!node) continue;
      std::visit([&](auto* target) { read(key, *node, *target); }, key.field(scene));
      scene.given[key.name] = {where(key.name, *node), node_text(*node, ValueStyle::kToml)};
    }
  }

  void check_consistency(Scene& scene) const {
    const SpecimenParams& sp = scene.specimen;
    if (scene.dimension == 2 && sp.shape != "rectangle")
      fail_key(scene, "specimen.shape", "must be rectangle in 2D", "dimension");
    if (scene.dimension == 3 && sp.shape == "rectangle")
      fail_key(scene, "specimen.shape", "must be one of cylinder|prism in 3D", "dimension");
    if (gravity_length != 0 && gravity_length != static_cast<std::size_t>(scene.dimension))
      fail_key(scene, "time.gravity", "must have " + std::to_string(scene.dimension) +
                                           " components, one per dimension", "dimension");

    const char* smallest = sp.width <= sp.height ? "specimen.width" : "specimen.height";
    double size = std::min(sp.width, sp.height);
    if (sp.shape == "prism" && sp.depth < size) {
      smallest = "specimen.depth";
      size = sp.depth;
    }
    // The slack keeps a size of exactly 10 radii, written in decimal, from failing by round-off.
    if (sp.mean_radius * kMinRadiiAcross > size * (1 + 1e-12)) {
      char limit[32];
      std::snprintf(limit, sizeof limit, "%g", size / kMinRadiiAcross);
      fail_key(scene, "specimen.mean_radius",
                std::string("must be <= ") + limit +
                    " m so that the specimen is at least 10 radii across",
                smallest);
    }

    // The particles packing would draw: the solid volume over the expected volume of a radius
    // uniform in [r_min, r_max] (the mean of r^d), before drawing 5e7 of them takes minutes.
    const double r_min = 2.0 * sp.mean_radius / (1.0 + sp.radius_ratio), r_max = sp.radius_ratio * r_min;
    const int d = scene.dimension;
    const double mean_power = r_max > r_min ? (std::pow(r_max, d + 1) - std::pow(r_min, d + 1)) / ((d + 1) * (r_max - r_min))
                                            : std::pow(r_min, d);
    const double volume = d == 2 ? sp.width * sp.height
                          : sp.shape == "cylinder" ? 0.25 * kPi * sp.width * sp.width * sp.height
                                                   : sp.width * sp.depth * sp.height;
    const double particles = (1.0 - sp.porosity) * volume / ((d == 2 ? kPi : 4.0 / 3.0 * kPi) * mean_power);
    if (sp.load_from.empty() && !(particles <= kMaxParticles)) {
      char count[32];
      std::snprintf(count, sizeof count, "%.3g", particles);
      fail_key(scene, "specimen.mean_radius",
               std::string("would pack about ") + count + " particles, more than 5e7: use larger particles or a smaller specimen",
               smallest);
    }

    if (scene.flat_joint.rings * scene.flat_joint.sectors > 32)
      fail_key(scene, "flat_joint.sectors", "rings x sectors must be at most 32 elements per joint",
                "flat_joint.rings");

    if (scene.acoustic_emission.enabled && !scene.flat_joint.enabled)
      fail_key(scene, "acoustic_emission.enabled", "needs flat joints: acoustic-emission sources are joint cracks",
                "flat_joint.enabled");

    if (scene.loading.lateral == "membrane" && !scene.membrane.enabled)
      fail_key(scene, "loading.lateral", "needs the membrane: set membrane.enabled = true", "membrane.enabled");
    if (scene.membrane.enabled && scene.loading.lateral != "membrane")
      fail_key(scene, "membrane.enabled", "the membrane replaces the lateral walls: set loading.lateral = \"membrane\"",
                "loading.lateral");

    // A Brazilian disc has no lateral surface: nothing for a membrane, or a 3D DIC surface, to wrap.
    if (scene.loading.mode == "brazilian" && scene.membrane.enabled)
      fail_key(scene, "membrane.enabled", "a Brazilian disc has no lateral surface for the membrane to wrap",
               "loading.mode");
    if (scene.loading.mode == "brazilian" && scene.dimension == 3 && scene.dic.enabled)
      fail_key(scene, "dic.enabled", "3D virtual DIC looks at the lateral surface, which a Brazilian disc does not have",
               "loading.mode");
    if (scene.loading.mode == "brazilian" && scene.dimension == 3 && sp.shape != "cylinder")
      fail_key(scene, "loading.mode", "a 3D Brazilian disc is cut from a cylinder (lab/brazilian.hpp)", "specimen.shape");
    const auto& ld = scene.loading;
    if (ld.platen_control == "adaptive" && ld.min_platen_speed > ld.platen_speed)
      fail_key(scene, "loading.min_platen_speed", "must be at most loading.platen_speed, the adaptive servo's fastest",
               "loading.platen_speed");
    if (scene.loading.mode == "triaxial" && !(scene.loading.confining_stress > 0))
      fail_key(scene, "loading.confining_stress", "must be > 0 (Pa) for a triaxial test",
                "loading.mode");
  }
};

std::string trim(const std::string& s) {
  auto first = s.find_first_not_of(" \t");
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(" \t") - first + 1);
}

// A --set value: a TOML value, or else the text itself as a string (`specimen.shape=cylinder`).
toml::table override_value(const std::string& text) {
  try {
    toml::table parsed = toml::parse("v = " + text);
    if (parsed.size() == 1 && parsed.contains("v")) return parsed;
  } catch (const toml::parse_error&) {
  }
  toml::table as_string;
  as_string.insert("v", text);
  return as_string;
}

// Puts "key=value" into the document at the dotted key, creating tables as needed.
void apply_override(Reader& reader, const std::string& text, const std::string& source) {
  auto eq = text.find('=');
  std::string path = eq == std::string::npos ? "" : trim(text.substr(0, eq));
  std::vector<std::string> parts = split(path, '.');
  bool well_formed = eq != std::string::npos;
  for (const std::string& part : parts) well_formed = well_formed && !part.empty();
  if (!well_formed)
    throw InputError(source + " " + toml_string(text) +
                     ": expected key=value with a dotted key, e.g. loading.confining_stress=3e6");

  toml::table* table = &reader.root;
  std::string prefix;
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    prefix += (i ? "." : "") + parts[i];
    toml::node* child = table->get(parts[i]);
    if (!child || !child->is_table()) {
      table->insert_or_assign(parts[i], toml::table{});
      reader.override_source[prefix] = source;
      child = table->get(parts[i]);
    }
    table = child->as_table();
  }
  toml::table value = override_value(trim(text.substr(eq + 1)));
  table->insert_or_assign(parts.back(), std::move(*value.get("v")));
  reader.override_source[path] = source;
}

}  // namespace

Scene parse_scene(const std::string& text, const std::string& source_name,
                  const std::vector<std::string>& overrides, const std::vector<std::string>& sources) {
  Reader reader;
  reader.source_name = source_name;
  reader.root = parse_toml(text, source_name);
  std::vector<std::string> override_sources(overrides.size(), "--set");
  for (std::size_t k = 0; k < sources.size() && k < overrides.size(); ++k) override_sources[k] = sources[k];
  for (std::size_t k = 0; k < overrides.size(); ++k) apply_override(reader, overrides[k], override_sources[k]);

  Scene scene;
  scene.source_name = source_name;  // the checks below name it
  reader.check_names();
  reader.read_keys(scene);
  reader.check_consistency(scene);
  scene.source_text = text;
  scene.source_name = source_name;
  scene.overrides = overrides;
  scene.override_sources = override_sources;
  return scene;
}

Scene load_scene(const std::string& path, const std::vector<std::string>& overrides,
                 const std::vector<std::string>& sources) {
  return parse_scene(read_text_file(path, "the scene file"), path, overrides, sources);
}

Scene with_override(const Scene& scene, const std::string& override_text, const std::string& source) {
  std::vector<std::string> overrides = scene.overrides, sources = scene.override_sources;
  overrides.push_back(override_text);
  sources.push_back(source);
  return parse_scene(scene.source_text, scene.source_name, overrides, sources);
}

void fail_key(const Scene& scene, const std::string& key, const std::string& message, const std::string& other) {
  Scene copy = scene;  // the key table's accessors take a mutable Scene
  const auto given = scene.given.find(key);
  const bool is_default = given == scene.given.end();
  const std::string where = is_default ? scene.source_name : given->second.where;
  const std::string value = is_default ? value_text(key_named(key), copy) + " (default)" : given->second.text;
  std::string text = message;
  if (!other.empty()) {
    const auto other_given = scene.given.find(other);
    text += " (" + other + " = " + value_text(key_named(other), copy) + ", " +
            (other_given == scene.given.end() ? std::string("default") : other_given->second.where) + ")";
  }
  throw InputError(value_message(where, key, value, text));
}

std::vector<std::pair<std::string, std::string>> resolved_parameters(const Scene& scene) {
  Scene copy = scene;  // the key table's accessors take a mutable Scene
  std::vector<std::pair<std::string, std::string>> out;
  for (const Key& key : kKeys) out.emplace_back(key.name, value_text(key, copy));
  return out;
}

std::vector<SceneKeyInfo> scene_keys() {
  struct TypeName {
    const char* operator()(double*) const { return "number"; }
    const char* operator()(int*) const { return "integer"; }
    const char* operator()(std::uint64_t*) const { return "integer"; }
    const char* operator()(bool*) const { return "boolean"; }
    const char* operator()(std::string*) const { return "string"; }
    const char* operator()(std::array<double, 3>*) const { return "array"; }
  };
  std::vector<SceneKeyInfo> out;
  for (const Key& key : kKeys)
    out.push_back({key.name, std::visit(TypeName{}, field_of(key)), key.range.lo, key.range.hi, key.range.lo_open,
                   key.range.hi_open, key.unit, key.choices, key.non_empty});
  return out;
}

}  // namespace fjdem
