#include "io/text.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/errors.hpp"

namespace fjdem {

// ---- Numbers as text -----------------------------------------------------------------------

std::string shortest_real(double v, int first_digits) {
  char buf[32];
  for (int digits = first_digits; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

std::string toml_real(double v, int first_digits) {
  std::string s = shortest_real(v, first_digits);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

std::string toml_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(c));
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string key_text(const std::string& dotted) {
  auto bare = [](const std::string& part) {
    return !part.empty() && std::all_of(part.begin(), part.end(), [](char c) {
      return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
    });
  };
  std::string out;
  for (std::size_t start = 0;;) {
    const std::size_t end = dotted.find('.', start);
    const std::string part = dotted.substr(start, end == std::string::npos ? std::string::npos : end - start);
    out += (start ? "." : "") + (bare(part) ? part : toml_string(part));
    if (end == std::string::npos) return out;
    start = end + 1;
  }
}

// ---- TOML values in messages ---------------------------------------------------------------

std::string node_text(const toml::node& node, ValueStyle style) {
  const bool toml = style == ValueStyle::kToml;
  if (auto* f = node.as_floating_point())
    return toml ? toml_real(f->get(), kPlainDigits) : shortest_real(f->get(), kShortDigits);
  if (auto* s = node.as_string()) return toml ? toml_string(s->get()) : "\"" + s->get() + "\"";
  if (auto* a = node.as_array(); a && toml) {
    std::string out = "[";
    for (std::size_t i = 0; i < a->size(); ++i) out += (i ? ", " : "") + node_text(*a->get(i), style);
    return out + "]";
  }
  if (node.is_table()) return "{...}";
  std::ostringstream os;
  node.visit([&os](const auto& n) { os << n; });
  return os.str();
}

std::optional<double> finite_number(const toml::node& node) {
  double v = 0;
  if (auto* f = node.as_floating_point()) {
    v = f->get();
  } else if (auto* i = node.as_integer()) {
    v = static_cast<double>(i->get());
  } else {
    return std::nullopt;
  }
  return std::isfinite(v) ? std::optional<double>(v) : std::nullopt;
}

std::string source_line(const std::string& source_name, const toml::source_region& region) {
  return source_name + ":" + std::to_string(region.begin.line);
}

std::string source_line(const std::string& source_name, const toml::node& node) {
  return source_line(source_name, node.source());
}

// ---- Reading -------------------------------------------------------------------------------

std::string not_a_regular_file(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  switch (status.type()) {
    case fs::file_type::regular: return "";
    case fs::file_type::not_found: return "no such file";
    case fs::file_type::directory: return "it is a folder, not a file";
    case fs::file_type::fifo: return "it is a FIFO, not a regular file";
    case fs::file_type::socket: return "it is a socket, not a regular file";
    case fs::file_type::block:
    case fs::file_type::character: return "it is a device, not a regular file";
    default: return ec ? ec.message() : "it is not a regular file";
  }
}

std::string read_text_file(const std::string& path, const std::string& what) {
  const std::string problem = not_a_regular_file(path);
  if (!problem.empty()) throw InputError(path + ": cannot read " + what + ": " + problem);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot read " + what);
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(path + ": cannot read " + what);
  return text.str();
}

toml::table parse_toml(const std::string& text, const std::string& source_name) {
  try {
    return toml::parse(text, std::string_view(source_name));
  } catch (const toml::parse_error& e) {
    throw InputError(source_line(source_name, e.source()) + ": TOML syntax error: " + std::string(e.description()));
  }
}

// ---- Messages ------------------------------------------------------------------------------

std::string value_message(const std::string& where, const std::string& key, const std::string& value,
                          const std::string& message) {
  return where + ": " + key + " = " + value + ": " + message;
}

std::string unknown_key_message(const std::string& section, const std::string& allowed) {
  return "unknown key; allowed" + (section.empty() ? "" : " in [" + section + "]") + ": " + allowed;
}

std::string joined(const std::vector<std::string>& names, const char* before, const char* after) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + (before + n + after);
  return out;
}

bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace fjdem
