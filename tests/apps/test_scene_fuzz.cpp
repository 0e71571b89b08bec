// Malformed scenes generated from the key table (fjdem::scene_keys(), so a new key is fuzzed
// without a new line here). Each must be refused with a one-line message that names the key (or,
// for a syntax error, the file and a line); given to the fjdem binary as a user would, `check` and
// `run` must both exit 2 with that message and leave the folder they ran in empty.
//
// Every case goes through the scene parser in this process (load_scene, as `check` and `run`
// call it, with draw_radii as `check` then does); a deterministic sample with every key and every
// kind of case in it goes through the binary too. A start of fjdem costs 25 to 40 ms of CPU,
// mostly before main (its 40 shared libraries), so the binary could carry only a few hundred of
// the ~2400 cases in well under a minute on 2 cores; what it adds to the parser's message (exit
// code 2, the "fjdem: error: " prefix, nothing written) is one path for every case, which the
// sample covers.
#include <catch2/catch.hpp>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/errors.hpp"
#include "io/scene.hpp"
#include "lab/packing.hpp"
#include "tests/support.hpp"

namespace fs = std::filesystem;

namespace {

using fjdem::SceneKeyInfo;

// fjdem processes at once, one per core: their starts are most of the test's time.
unsigned thread_count() { return std::max(1u, std::thread::hardware_concurrency()); }

// A small valid 2D scene that packs in a few steps, so that a case wrongly accepted by `run`
// costs seconds, not minutes. Each key is written in its table; a case replaces or adds one.
struct BaseKey {
  std::string name, value;
};
const std::vector<BaseKey> kBase = {
    {"title", "\"fuzz base\""},       {"dimension", "2"},
    {"seed", "5"},                    {"specimen.width", "0.01"},
    {"specimen.height", "0.02"},      {"specimen.mean_radius", "0.5e-3"},
    {"specimen.expansion_steps", "10"}, {"specimen.max_relax_steps", "10"},
    {"flat_joint.enabled", "true"},   {"output.sample_interval", "10"},
};

std::string section_of(const std::string& key) {
  const auto dot = key.find('.');
  return dot == std::string::npos ? "" : key.substr(0, dot);
}

std::string member_of(const std::string& key) {
  const auto dot = key.find('.');
  return dot == std::string::npos ? key : key.substr(dot + 1);
}

// The base scene with `key = value` in place of the base's own line for that key, or added to its
// table; an empty value drops the key. `dropped_table` leaves a table out, for cases that give it
// in another form (a duplicate would be a syntax error, not the case meant).
std::string scene_with(const std::string& key = "", const std::string& value = "",
                       const std::string& dropped_table = "") {
  std::vector<std::string> tables{""};
  for (const auto& k : fjdem::scene_keys())
    if (section_of(k.name) != tables.back()) tables.push_back(section_of(k.name));
  std::string text;
  for (const std::string& table : tables) {
    if (!dropped_table.empty() && table == dropped_table) continue;
    std::string body;
    for (const auto& b : kBase)
      if (section_of(b.name) == table && b.name != key) body += member_of(b.name) + " = " + b.value + "\n";
    if (!value.empty() && section_of(key) == table) body += member_of(key) + " = " + value + "\n";
    if (body.empty()) continue;
    text += (table.empty() ? "" : "\n[" + table + "]\n") + body;
  }
  return text;
}

// A double as a TOML float that reads back to the same double (17 digits always do).
std::string real_text(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  std::string s = buf;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

std::string int_text(double v) { return std::to_string(static_cast<long long>(v)); }

// What a case must do. kRefuse: an InputError naming `names`. kAccept: no error, or one from a
// cross-key rule (naming `names` and, in its "(other = ...)", a second key); an accepted case goes
// to `check` only, as `run` would pack a specimen.
enum class Expect { kRefuse, kAccept };

struct Case {
  std::string label;
  std::string text;                // the scene file
  std::vector<std::string> sets;   // --set arguments
  Expect expect = Expect::kRefuse;
  std::vector<std::string> names;  // what the message must contain, e.g. the key and "--set"
  bool file_line = true;           // the message names the scene file and a line: "PATH:N"
  bool binary = false;             // in the sample given to the fjdem binary
};

// A value for `key` and whether the key's rules allow it.
struct Value {
  std::string label, text;
  bool allowed;
};

// Every value of another TOML type than the key's (a date is no key's type).
std::vector<Value> wrong_types(const SceneKeyInfo& key) {
  std::vector<Value> v;
  if (key.type != "string") v.push_back({"a string", "\"1\"", false});
  if (key.type != "boolean") v.push_back({"a boolean", "true", false});
  if (key.type == "boolean" || key.type == "string") {
    v.push_back({"an integer", "1", false});
    v.push_back({"a float", "1.5", false});
  }
  if (key.type == "integer") {
    // A float, even an integral one inside the range, is not an integer.
    const double inside = std::isfinite(key.lo) ? key.lo + (key.lo_open ? 1 : 0) : 1;
    v.push_back({"an integral float", real_text(inside), false});
    v.push_back({"a fractional float", real_text(inside + 0.5), false});
  }
  if (key.type == "array") {
    v.push_back({"a number", "1.0", false});
    v.push_back({"an empty array", "[]", false});
    v.push_back({"one component", "[1.0]", false});
    v.push_back({"four components", "[0.0, 0.0, 0.0, 0.0]", false});
    v.push_back({"a string component", "[\"0\", 0.0]", false});
    v.push_back({"a boolean component", "[true, 0.0]", false});
    v.push_back({"a nested array", "[[0.0], [0.0]]", false});
    v.push_back({"a nan component", "[nan, 0.0]", false});
    v.push_back({"an inf component", "[0.0, -inf]", false});
  } else {
    v.push_back({"an array", key.type == "string" ? "[\"rectangle\"]" : "[1]", false});
  }
  v.push_back({"an inline table", "{ x = 1 }", false});
  v.push_back({"a date", "1979-05-27", false});
  return v;
}

// The finite bounds, the values just past them and, allowed, at or just inside them.
std::vector<Value> bounds(const SceneKeyInfo& key) {
  std::vector<Value> v;
  const bool integer = key.type == "integer";
  auto side = [&](double bound, bool is_open, double outward) {
    if (!std::isfinite(bound)) return;
    const double inward = -outward;
    if (integer) {
      // Integer keys: the bound, and one step past it or in from it.
      v.push_back({"the bound", int_text(bound), !is_open});
      v.push_back({"one past the bound", int_text(bound + outward), false});
      if (is_open) v.push_back({"one in from the bound", int_text(bound + inward), true});
      return;
    }
    v.push_back({"the bound", real_text(bound), !is_open});
    // The next double outside and, for an open bound, the next one inside: the edge itself.
    v.push_back({"the next double past the bound", real_text(std::nextafter(bound, outward * HUGE_VAL)), false});
    if (is_open)
      v.push_back({"the next double inside the bound", real_text(std::nextafter(bound, inward * HUGE_VAL)), true});
    // An integral bound also as a TOML integer, which number keys read as a number.
    if (bound == std::floor(bound) && std::fabs(bound) < 1e15)
      v.push_back({"the bound as an integer", int_text(bound), !is_open});
  };
  if (key.type == "number" || integer) {
    side(key.lo, key.lo_open, -1);
    side(key.hi, key.hi_open, +1);
  }
  if (key.type == "number") {
    v.push_back({"nan", "nan", false});
    v.push_back({"inf", "inf", false});
    v.push_back({"-inf", "-inf", false});
  }
  return v;
}

std::vector<std::string> split_choices(const std::string& choices) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (std::size_t end; (end = choices.find('|', start)) != std::string::npos; start = end + 1)
    out.push_back(choices.substr(start, end - start));
  out.push_back(choices.substr(start));
  return out;
}

std::vector<Value> strings(const SceneKeyInfo& key) {
  std::vector<Value> v;
  if (key.type != "string") return v;
  if (!key.choices.empty()) {
    for (const std::string& c : split_choices(key.choices)) v.push_back({"the choice " + c, "\"" + c + "\"", true});
    const std::string first = split_choices(key.choices).front();
    v.push_back({"not a choice", "\"not_" + first + "\"", false});
    // Choices are matched exactly: no case folding, no trimming.
    std::string upper = first;
    for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    v.push_back({"a choice in capitals", "\"" + upper + "\"", false});
    v.push_back({"a choice with a trailing space", "\"" + first + " \"", false});
    v.push_back({"the empty string", "\"\"", false});
  } else if (key.non_empty) {
    v.push_back({"the empty string", "\"\"", false});
  }
  return v;
}

std::vector<Value> values_of(const SceneKeyInfo& key) {
  std::vector<Value> v = wrong_types(key);
  for (auto&& part : {bounds(key), strings(key)}) v.insert(v.end(), part.begin(), part.end());
  return v;
}

// The binary's sample: for key k, one value, from the file for even k and through --set for odd,
// rotating through the key's values so that every kind of value meets the binary across the keys.
std::vector<Case> key_cases() {
  std::vector<Case> cases;
  std::size_t k = 0;
  for (const SceneKeyInfo& key : fjdem::scene_keys()) {
    const std::vector<Value> values = values_of(key);
    for (std::size_t j = 0; j < values.size(); ++j) {
      const Value& value = values[j];
      const Expect expect = value.allowed ? Expect::kAccept : Expect::kRefuse;
      cases.push_back({key.name + " = " + value.text + " (" + value.label + ")", scene_with(key.name, value.text), {},
                       expect, {key.name}, true, k % 2 == 0 && j == k / 2 % values.size()});
      // The same value through --set, on the base scene (which may already give the key).
      cases.push_back({"--set " + key.name + "=" + value.text + " (" + value.label + ")", scene_with(),
                       {key.name + "=" + value.text}, expect, {key.name, "--set"}, false,
                       k % 2 == 1 && j == k / 2 % values.size()});
    }
    // The key as a table of its own: [section.key] (or [key] for a top-level key).
    const std::string text = scene_with(key.name) + "\n[" + key.name + "]\nx = 1\n";
    cases.push_back({"[" + key.name + "] as a table", text, {}, Expect::kRefuse, {key.name}, true, k % 8 == 0});
    ++k;
  }
  return cases;
}

std::vector<std::string> tables() {
  std::vector<std::string> out;
  for (const auto& k : fjdem::scene_keys())
    if (!section_of(k.name).empty() && (out.empty() || out.back() != section_of(k.name)))
      out.push_back(section_of(k.name));
  return out;
}

// The binary's sample: the top-level cases, and one of the eight per table, rotating.
std::vector<Case> name_cases() {
  std::vector<Case> cases;
  const std::string base = scene_with();
  cases.push_back({"an unknown top-level key", "bogus_key = 1\n" + base, {}, Expect::kRefuse, {"bogus_key"}});
  cases.push_back({"an unknown table", base + "\n[bogus_table]\nx = 1\n", {}, Expect::kRefuse, {"bogus_table"}});
  cases.push_back({"an unknown empty table", base + "\n[bogus_table]\n", {}, Expect::kRefuse, {"bogus_table"}});
  cases.push_back({"--set of an unknown key", base, {"bogus_key=1"}, Expect::kRefuse, {"bogus_key", "--set"}, false});
  // Quoted keys may hold any character; a newline in one must not break the message's one line.
  cases.push_back({"an unknown quoted key with a newline", "\"bogus\\nkey\" = 1\n" + base, {}, Expect::kRefuse,
                   {"bogus"}});
  cases.push_back({"an unknown quoted key with a newline in a table", base + "\n[material]\n\"bogus\\nkey\" = 1\n", {},
                   Expect::kRefuse, {"material.", "bogus"}});
  cases.push_back({"an unknown quoted table with a newline", base + "\n[\"bogus\\ntable\"]\nx = 1\n", {},
                   Expect::kRefuse, {"bogus"}});
  cases.push_back({"an unknown quoted key with an escape character", "\"bogus\\u001bkey\" = 1\n" + base, {},
                   Expect::kRefuse, {"bogus"}});
  cases.push_back({"--set of an unknown key with a newline", base, {"bogus\nkey=1"}, Expect::kRefuse,
                   {"bogus", "--set"}, false});
  // --set itself malformed: no =, no key, an empty part of the dotted key.
  for (const std::string set : {"material.density", "=1", ".density=1", "material..density=1", "material.=1",
                                "bogus\nkey"})
    cases.push_back({"--set " + set, base, {set}, Expect::kRefuse, {"--set"}, false});
  for (Case& c : cases) c.binary = true;
  std::size_t t = 0;
  for (const std::string& table : tables()) {
    // The base without this table, which each case gives in its own form (a second [table]
    // would be a syntax error, not the case meant).
    const std::string others = scene_with("", "", table);
    const std::string bogus = table + ".bogus_key";
    std::vector<Case> per_table = {
        {"an unknown key in [" + table + "]", others + "\n[" + table + "]\nbogus_key = 1\n", {}, Expect::kRefuse,
         {bogus}},
        {"an unknown key in [" + table + "] as a dotted key", bogus + " = 1\n" + others, {}, Expect::kRefuse, {bogus}},
        {"an unknown key in [" + table + "] as an inline table", table + " = { bogus_key = 1 }\n" + others, {},
         Expect::kRefuse, {bogus}},
        {"a table inside [" + table + "]", base + "\n[" + table + ".bogus_table]\nx = 1\n", {}, Expect::kRefuse,
         {table + ".bogus_table"}},
        {"[" + table + "] given as a value", table + " = 5\n" + others, {}, Expect::kRefuse, {table}},
        {"[" + table + "] given as an array of tables", others + "\n[[" + table + "]]\n", {}, Expect::kRefuse,
         {table}},
        {"--set of an unknown key in [" + table + "]", base, {bogus + "=1"}, Expect::kRefuse, {bogus, "--set"}, false},
        {"--set of [" + table + "] as a value", base, {table + "=5"}, Expect::kRefuse, {table, "--set"}, false},
    };
    for (std::size_t j = 0; j < per_table.size(); ++j) {
      per_table[j].binary = j == t % per_table.size();
      cases.push_back(per_table[j]);
    }
    ++t;
  }
  return cases;
}

// Syntax errors: the message names the file and a line; no key to name.
std::vector<Case> syntax_cases() {
  const std::string base = scene_with();
  std::vector<Case> cases;
  auto add = [&](const std::string& label, const std::string& text) {
    cases.push_back({label, text, {}, Expect::kRefuse, {}, true, true});
  };
  add("a duplicate table", base + "\n[specimen]\nwidth = 0.01\n");
  add("a duplicate empty table", "[material]\n[material]\n" + base);
  add("a duplicate key", "dimension = 2\n" + base);
  add("a duplicate key in a table", base + "\n[material]\ndensity = 2500.0\ndensity = 2500.0\n");
  add("a table after the same table's dotted key", "material.density = 2500.0\n" + base + "\n[material]\n");
  add("a missing closing bracket", base + "\n[material\ndensity = 2500.0\n");
  add("a missing closing double bracket", base + "\n[[material]\n");
  add("an unterminated string", "title = \"fuzz\n" + base);
  add("an unterminated array", base + "\n[time]\ngravity = [0.0, -9.81\n");
  add("a key without a value", base + "\n[material]\ndensity =\n");
  add("a key without =", base + "\n[material]\ndensity\n");
  add("= without a key", base + "\n[material]\n= 2500.0\n");
  add("two values on a line", base + "\n[material]\ndensity = 2500.0 2600.0\n");
  add("an integer past 64 bits", base + "\n[material]\ndensity = 99999999999999999999\n");
  add("a bad escape in a string", "title = \"a\\qb\"\n" + base);
  add("an empty table name", base + "\n[]\n");
  add("a NUL byte in a value", "title = \"a" + std::string(1, '\0') + "b\"\n" + base);
  add("a NUL byte between lines", base + std::string(1, '\0') + "\n");
  add("a NUL byte alone", std::string(1, '\0'));
  add("invalid UTF-8 in a string", "title = \"\xc3\x28\"\n" + base);
  add("invalid UTF-8 in a comment", "# \xff\xfe\n" + base);
  add("invalid UTF-8 as a key", "\xff = 1\n" + base);
  add("an overlong UTF-8 encoding", "title = \"\xc0\xaf\"\n" + base);
  add("a UTF-16 byte-order mark", "\xff\xfe" + base);
  return cases;
}

// Random bytes, deterministic: mt19937's raw output is fixed by the standard (unlike its
// distributions). Half the files draw from all 256 bytes, half from TOML's own punctuation, which
// gets past the first character into deeper parser states. Every eighth goes to the binary.
std::vector<Case> random_cases() {
  std::mt19937 bits(20240523);
  const std::string toml_chars = "[]{}=\"'.,#\n \t-+_abcdefxyz0123456789eE:";
  std::vector<Case> cases;
  for (int i = 0; i < 80; ++i) {
    const std::size_t length = 16 + bits() % 240;
    std::string text;
    for (std::size_t j = 0; j < length; ++j)
      text += i % 2 ? toml_chars[bits() % toml_chars.size()] : static_cast<char>(bits() & 0xff);
    cases.push_back({"random bytes #" + std::to_string(i), text, {}, Expect::kRefuse, {}, true, i % 8 == 0});
  }
  return cases;
}

bool names(const std::string& message, const std::string& what) { return message.find(what) != std::string::npos; }

// "PATH:N" somewhere in the message, N a line number.
bool names_file_line(const std::string& message, const std::string& path) {
  for (auto at = message.find(path + ":"); at != std::string::npos; at = message.find(path + ":", at + 1)) {
    const std::size_t first = at + path.size() + 1;
    if (first < message.size() && std::isdigit(static_cast<unsigned char>(message[first]))) return true;
  }
  return false;
}

// What load_scene (and, for `check`, draw_radii) made of a case: its InputError's message, if any.
struct Parsed {
  bool refused = false;
  std::string message;
  std::string other;  // any other exception: always wrong
};

// A case for the binary is read from its file as the binary does; the others are parsed from
// their text under the same name (load_scene reads the file and calls parse_scene), which
// spares the test thousands of file writes.
Parsed parse_in_process(const Case& c, const fs::path& scene) {
  Parsed p;
  try {
    fjdem::draw_radii(c.binary ? fjdem::load_scene(scene.string(), c.sets)
                               : fjdem::parse_scene(c.text, scene.string(), c.sets));
  } catch (const fjdem::InputError& e) {
    p.refused = true;
    p.message = e.what();
  } catch (const std::exception& e) {
    p.other = e.what();
  }
  return p;
}

// Everything the parser got wrong in a case, one line each; empty when it is right.
std::string parser_problems(const Case& c, const Parsed& p, const std::string& scene_path) {
  if (!p.other.empty()) return "threw something other than an InputError: " + p.other + "\n";
  if (c.expect == Expect::kAccept && !p.refused) return "";
  if (!p.refused) return "accepted\n";
  std::string problems;
  const std::string& m = p.message;
  if (m.find_first_of("\r\n") != std::string::npos) problems += "the message is more than one line\n";
  for (const std::string& n : c.names)
    if (!names(m, n)) problems += "the message does not name " + n + "\n";
  if (c.file_line && !names_file_line(m, scene_path)) problems += "the message does not name the file and a line\n";
  if (c.expect == Expect::kAccept) {
    bool other = false;
    for (const auto& k : fjdem::scene_keys()) other = other || names(m, "(" + k.name + " = ");
    if (!other) problems += "refused an allowed value without naming the other key of a cross-key rule\n";
  }
  return problems;
}

struct Outcome {
  int code = -1;
  std::string output;  // stdout and stderr
};

// fjdem with `args`, in the folder `cwd`: its stdout and stderr together, and its exit code.
// fork and exec rather than std::system: no shell and no timeout(1) to start (together they
// doubled the cost of a case), nothing to quote, and safe from several threads at once, as each
// pipe is closed on exec in every other child. alarm() outlives the exec, so a hang is killed
// (exit -1, a failure) instead of stalling the suite; a refusal takes milliseconds.
Outcome run_fjdem(const std::vector<std::string>& args, const fs::path& cwd) {
  std::vector<std::string> words{FJDEM_BINARY};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  const std::string dir = cwd.string();
  Outcome out;
  int pipe_fds[2];
  if (pipe2(pipe_fds, O_CLOEXEC) != 0) return out;
  const pid_t pid = fork();
  if (pid == 0) {
    // Only async-signal-safe calls between fork and exec.
    if (chdir(dir.c_str()) != 0) _exit(127);
    dup2(pipe_fds[1], STDOUT_FILENO);
    dup2(pipe_fds[1], STDERR_FILENO);
    alarm(20);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(pipe_fds[1]);
  char buf[4096];
  for (ssize_t n; (n = read(pipe_fds[0], buf, sizeof buf)) > 0;) out.output.append(buf, static_cast<std::size_t>(n));
  close(pipe_fds[0]);
  int status = 0;
  if (pid > 0 && waitpid(pid, &status, 0) == pid && WIFEXITED(status)) out.code = WEXITSTATUS(status);
  return out;
}

// fjdem `verb` on a case's scene, in `cwd`, an empty folder that must stay empty.
Outcome run_verb(const std::string& verb, const Case& c, const fs::path& scene, const fs::path& cwd,
                 std::string& problems) {
  std::vector<std::string> args{verb, scene.string()};
  if (verb == "run") args.push_back("-q");
  for (const std::string& s : c.sets) args.insert(args.end(), {"--set", s});
  const Outcome r = run_fjdem(args, cwd);
  if (!fs::is_empty(cwd)) problems += verb + " left files in the folder it ran in\n";
  return r;
}

// Everything the binary got wrong: `check`, and `run` for a refused case, must exit 2 with
// exactly "fjdem: error: " and the parser's message on one line, or `check` exit 0 when the
// parser accepted.
std::string binary_problems(const Case& c, const Parsed& p, const fs::path& folder) {
  std::string problems;
  const fs::path scene = folder / "scene.toml", cwd = folder / "cwd";
  fs::create_directories(cwd);
  const std::string expected = "fjdem: error: " + p.message + "\n";
  std::vector<std::string> verbs{"check"};
  if (c.expect == Expect::kRefuse) verbs.push_back("run");
  for (const std::string& verb : verbs) {
    const Outcome r = run_verb(verb, c, scene, cwd, problems);
    if (!p.refused && r.code != 0) problems += verb + " exit " + std::to_string(r.code) + " on an accepted scene\n";
    if (p.refused && (r.code != 2 || r.output != expected))
      problems += verb + " exit " + std::to_string(r.code) + " (not 2) or not the parser's message: " + r.output;
  }
  return problems;
}

// Parses each case here, gives the binary's sample (a folder each) to the binary on a few
// threads, and judges every case on this thread (Catch2's assertions are not thread-safe).
void run_cases(const std::vector<Case>& all) {
  std::vector<Case> cases;
  for (const Case& c : all)
    cases.push_back(c);
  const fs::path dir = fjdem::testing::scratch("scene_fuzz");
  auto folder = [&](std::size_t i) { return dir / std::to_string(i); };
  std::vector<Parsed> parsed(cases.size());
  std::vector<std::string> problems(cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i) {
    if (cases[i].binary) {
      fs::create_directories(folder(i));
      std::ofstream(folder(i) / "scene.toml", std::ios::binary) << cases[i].text;
    }
    parsed[i] = parse_in_process(cases[i], folder(i) / "scene.toml");
    problems[i] = parser_problems(cases[i], parsed[i], (folder(i) / "scene.toml").string());
  }
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i; (i = next++) < cases.size();)
      if (cases[i].binary) problems[i] += binary_problems(cases[i], parsed[i], folder(i));
  };
  std::vector<std::thread> threads;
  for (unsigned t = 0; t < thread_count(); ++t) threads.emplace_back(work);
  for (auto& t : threads) t.join();
  std::size_t given_to_binary = 0;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    given_to_binary += cases[i].binary;
    INFO(cases[i].label << "\n" << parsed[i].message << "\n" << problems[i]);
    CHECK(problems[i].empty());
  }
  CHECK(given_to_binary > 0);
  fs::remove_all(dir);
}

}  // namespace

TEST_CASE("every key refuses each wrong type, each value past its bounds and each non-choice, naming the key",
          "[cli][fuzz]") {
  run_cases(key_cases());
}

TEST_CASE("unknown keys and tables, and tables given as values, are refused naming them", "[cli][fuzz]") {
  run_cases(name_cases());
}

TEST_CASE("TOML syntax errors, NUL bytes and invalid UTF-8 are refused naming the file and line", "[cli][fuzz]") {
  run_cases(syntax_cases());
}

TEST_CASE("random bytes are refused naming the file and line", "[cli][fuzz]") { run_cases(random_cases()); }

TEST_CASE("an empty scene, or one of only comments and blank lines, is the all-defaults scene", "[cli][fuzz]") {
  // Every key has a default, so a regular file with nothing in it is a valid scene; `check` only,
  // as `run` would pack the default specimen.
  for (const std::string text : {"", "\n\n", "# nothing here\n", "  \t\n# a comment\n\n"}) {
    const fs::path scene = fjdem::testing::scratch("empty_scene.toml");
    std::ofstream(scene, std::ios::binary) << text;
    const Outcome r = run_fjdem({"check", scene.string()}, scene.parent_path());
    INFO(r.output);
    CHECK(r.code == 0);
    CHECK(names(r.output, "is valid"));
    fs::remove(scene);
  }
}
