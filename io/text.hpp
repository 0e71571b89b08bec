// Text helpers of the TOML readers (the scene parser, the targets file of `fjdem calibrate`):
// values as text, where a value stands, and the parts their error messages share.
// Host only: it includes toml++, so a file that includes it is built without Kokkos
// (fjdem_host_only in CMakeLists.txt).
#pragma once
#include <optional>
#include <string>
#include <vector>

#include <toml++/toml.h>

namespace fjdem {

// ---- Numbers as text -----------------------------------------------------------------------

// Where the search for the shortest text starts: from 15 digits a value comes out in plain
// decimals up to 1e15 (3000000), from 6 (%g's own) in exponent form from 1e6 on (3e+06).
constexpr int kPlainDigits = 15;
constexpr int kShortDigits = 6;

// The shortest "%.Ng" text, N from first_digits up to 17, that reads back to the same double.
std::string shortest_real(double v, int first_digits);

// The same, kept a TOML float: an integral text gets ".0".
std::string toml_real(double v, int first_digits);

// A TOML basic string: quoted, with escapes.
std::string toml_string(const std::string& s);

// A dotted key as TOML writes it: each part bare where it can be, else quoted with escapes, so
// that a quoted key holding a newline keeps a message on one line.
std::string key_text(const std::string& dotted);

// ---- TOML values in messages ---------------------------------------------------------------

// How node_text writes a value. kToml: as TOML (the scene: 3000000.0, "a\"b", [1.0, 2.0]);
// kShort: numbers in their shortest %g form (the targets file: 3e+06), strings quoted as they
// are, arrays as toml++ prints them.
enum class ValueStyle { kToml, kShort };

// A value given in a file or in --set, for error messages: one line.
std::string node_text(const toml::node& node, ValueStyle style);

// A finite float or an integer, as a double.
std::optional<double> finite_number(const toml::node& node);

// "scene.toml:12": the file and the line where a node, or a syntax error, stands.
std::string source_line(const std::string& source_name, const toml::source_region& region);
std::string source_line(const std::string& source_name, const toml::node& node);

// ---- Reading -------------------------------------------------------------------------------

// Why `path` cannot be read as a regular file ("no such file", "it is a folder, not a file", "it
// is a FIFO, not a regular file", ...), or "" when it can be. Checked before opening, so that a
// folder is never read as an empty file and a FIFO never blocks.
std::string not_a_regular_file(const std::string& path);

// The whole file; an InputError "PATH: cannot read WHAT: WHY" when it cannot be read.
std::string read_text_file(const std::string& path, const std::string& what);

// Parses TOML text; a syntax error is an InputError "NAME:LINE: TOML syntax error: ...".
toml::table parse_toml(const std::string& text, const std::string& source_name);

// ---- Messages ------------------------------------------------------------------------------

// "WHERE: KEY = VALUE: MESSAGE", the form of every error about a given value.
std::string value_message(const std::string& where, const std::string& key, const std::string& value,
                          const std::string& message);

// "unknown key; allowed in [SECTION]: ALLOWED", or "unknown key; allowed: ALLOWED" at the top.
std::string unknown_key_message(const std::string& section, const std::string& allowed);

// "a, b, c"; each name between `before` and `after` ("[a], [b]").
std::string joined(const std::vector<std::string>& names, const char* before = "", const char* after = "");

bool contains(const std::vector<std::string>& names, const std::string& name);

}  // namespace fjdem
