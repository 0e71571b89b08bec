// The HDF5 output file: what is written reads back (with plain HDF5 calls, independent of
// OutputFile), misuse is refused, and a killed run leaves a file that holds every flushed row.
#include <catch2/catch.hpp>
#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/errors.hpp"
#include "io/output.hpp"

namespace {

namespace fs = std::filesystem;
using Catch::Matchers::Contains;

// A fresh folder under the system temporary folder, removed with its contents at the end.
struct TempFolder {
  fs::path path;
  TempFolder() {
    std::string pattern = (fs::temp_directory_path() / "fjdem-test-output-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path = pattern;
  }
  ~TempFolder() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;
  std::string file(const std::string& name) const { return (path / name).string(); }
};

fjdem::Scene test_scene() {
  fjdem::Scene scene;
  scene.title = "output test";
  scene.dimension = 3;
  scene.seed = 7;
  scene.source_name = "tests/scene.toml";
  scene.source_text = "title = \"output test\"\ndimension = 3\n# ünïcödé comment\n";
  scene.overrides = {"loading.confining_stress=3e6", "specimen.shape=\"cylinder\""};
  return scene;
}

fjdem::RunInfo test_info() {
  fjdem::RunInfo info;
  info.version = "0.1.0-test";
  info.backend = "Serial";
  info.threads = 1;
  return info;
}

// Values with full 53-bit mantissas plus the awkward ones (-0, subnormal, huge), so that any
// conversion or rounding on the way through the file would change bits.
fjdem::SpecimenData test_specimen(std::size_t n, int dimension) {
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  fjdem::SpecimenData s;
  s.dimension = dimension;
  s.shape = dimension == 2 ? "rectangle" : "cylinder";
  s.width = 0.05 / 3.0;
  s.depth = std::nextafter(0.05, 1.0);
  s.height = 0.1 * M_PI;
  s.porosity = 1.0 / 7.0;
  s.coordination = 4.123456789012345;
  s.locked_in_stress = -1.2345678901234567e5;
  s.mean_overlap_ratio = 3.0e-3 / 11.0;
  s.floaters_removed = 17;
  s.seed = 0xFEDCBA9876543210ull;  // above 2^53: survives only if never converted to double
  for (std::size_t i = 0; i < n * static_cast<std::size_t>(dimension); ++i) {
    s.x.push_back(uniform(rng) * 0.05 - 0.025);
  }
  for (std::size_t i = 0; i < n; ++i) s.radius.push_back(0.42e-3 * (0.6 + uniform(rng)));
  if (n >= 3) {
    s.x[0] = -0.0;
    s.x[1] = 5e-324;
    s.radius[2] = 1e300;
  }
  return s;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Plain-HDF5 reading, independent of OutputFile. A file of a running or killed writer carries
// the SWMR-writer mark and opens only as a SWMR reader; a closed one opens either way.
struct H5Reader {
  hid_t file = -1;
  explicit H5Reader(const std::string& path) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    // Few metadata read attempts: HDF5's default 100, with doubling sleeps, would hang for ever
    // on a damaged file instead of failing the test.
    hid_t access_list = H5Pcreate(H5P_FILE_ACCESS);
    H5Pset_metadata_read_attempts(access_list, 20);
    file = H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, access_list);
    H5Pclose(access_list);
    if (file < 0) file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  }
  ~H5Reader() {
    if (file >= 0) H5Fclose(file);
  }
  H5Reader(const H5Reader&) = delete;
  H5Reader& operator=(const H5Reader&) = delete;

  bool has(const std::string& name) const {
    return H5Lexists(file, name.c_str(), H5P_DEFAULT) > 0;
  }

  std::vector<hsize_t> shape(const std::string& name) const {
    hid_t dataset = H5Dopen2(file, name.c_str(), H5P_DEFAULT);
    hid_t space = H5Dget_space(dataset);
    const int rank = H5Sget_simple_extent_ndims(space);
    std::vector<hsize_t> dims(rank > 0 ? rank : 0);
    if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    H5Sclose(space);
    H5Dclose(dataset);
    return dims;
  }

  template <class T>
  std::vector<T> read(const std::string& name, hid_t memory_type) const {
    std::size_t n = 1;
    for (hsize_t d : shape(name)) n *= d;
    std::vector<T> values(n);
    hid_t dataset = H5Dopen2(file, name.c_str(), H5P_DEFAULT);
    if (n > 0) H5Dread(dataset, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
    H5Dclose(dataset);
    return values;
  }
  std::vector<double> doubles(const std::string& name) const {
    return read<double>(name, H5T_NATIVE_DOUBLE);
  }

  static hid_t string_type() {
    hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, H5T_VARIABLE);
    H5Tset_cset(type, H5T_CSET_UTF8);
    return type;
  }
  static std::vector<std::string> take(std::vector<char*>& buffers) {
    std::vector<std::string> texts;
    for (char* b : buffers) {
      texts.emplace_back(b != nullptr ? b : "");
      H5free_memory(b);
    }
    return texts;
  }
  std::vector<std::string> strings(const std::string& name) const {
    std::size_t n = 1;
    for (hsize_t d : shape(name)) n *= d;
    std::vector<char*> buffers(n, nullptr);
    hid_t dataset = H5Dopen2(file, name.c_str(), H5P_DEFAULT);
    hid_t type = string_type();
    if (n > 0) H5Dread(dataset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffers.data());
    H5Tclose(type);
    H5Dclose(dataset);
    return take(buffers);
  }
  std::vector<std::string> string_attribute(const std::string& object, const char* name) const {
    hid_t attribute = H5Aopen_by_name(file, object.c_str(), name, H5P_DEFAULT, H5P_DEFAULT);
    hid_t space = H5Aget_space(attribute);
    std::vector<char*> buffers(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space)));
    hid_t type = string_type();
    H5Aread(attribute, type, buffers.data());
    H5Tclose(type);
    H5Sclose(space);
    H5Aclose(attribute);
    return take(buffers);
  }
  template <class T>
  T number_attribute(const std::string& object, const char* name, hid_t memory_type) const {
    T value{};
    hid_t attribute = H5Aopen_by_name(file, object.c_str(), name, H5P_DEFAULT, H5P_DEFAULT);
    H5Aread(attribute, memory_type, &value);
    H5Aclose(attribute);
    return value;
  }
};

// Row `i` of the test table: every value is an exact function of i, so order shows.
std::vector<double> test_row(int i) { return {double(i), 1e-3 * i, -0.5 * i * i}; }

std::vector<std::vector<double>> test_frame(std::size_t particles, int k) {
  std::vector<double> x(particles * 3), radius(particles);
  for (std::size_t p = 0; p < particles; ++p) {
    for (int d = 0; d < 3; ++d) x[3 * p + d] = 1000.0 * k + 10.0 * p + d;
    radius[p] = 1e-3 * (k + 1) + 1e-6 * p;
  }
  return {x, radius};
}

bool all_present(const std::vector<double>& values, std::size_t begin, std::size_t end) {
  for (std::size_t i = begin; i < end; ++i) {
    if (std::isnan(values[i])) return false;
  }
  return true;
}

// The checks of a killed run's file shared by both kill tests, following the reading rule of
// docs/output.md: the shortest column, less trailing rows that hold the fill value (NaN).
// Returns the complete rows.
std::size_t check_killed_file(const std::string& path, std::size_t min_rows) {
  H5Reader reader(path);
  REQUIRE(reader.file >= 0);
  const auto step = reader.doubles("/time_series/step");
  const auto time = reader.doubles("/time_series/time");
  const auto stress = reader.doubles("/time_series/stress");
  std::size_t rows = std::min({step.size(), time.size(), stress.size()});
  while (rows > 0 && !(all_present(step, rows - 1, rows) && all_present(time, rows - 1, rows) &&
                       all_present(stress, rows - 1, rows))) {
    --rows;
  }
  CHECK(rows >= min_rows);
  bool in_order = true;
  for (std::size_t i = 0; i < rows; ++i) {
    const auto row = test_row(static_cast<int>(i));
    in_order = in_order && step[i] == row[0] && time[i] == row[1] && stress[i] == row[2];
  }
  CHECK(in_order);

  const std::size_t particles = 50;
  const auto frame_step = reader.read<std::int64_t>("/frames/step", H5T_NATIVE_INT64);
  const auto x = reader.doubles("/frames/x");
  const auto radius = reader.doubles("/frames/radius");
  std::size_t frames =
      std::min({frame_step.size(), x.size() / (3 * particles), radius.size() / particles});
  while (frames > 0 && !(frame_step[frames - 1] != -1 &&
                         all_present(x, 3 * particles * (frames - 1), 3 * particles * frames) &&
                         all_present(radius, particles * (frames - 1), particles * frames))) {
    --frames;
  }
  CHECK(frames >= 1);
  bool frames_in_order = true;
  for (std::size_t k = 0; k < frames; ++k) {
    const auto expected = test_frame(particles, static_cast<int>(k));
    frames_in_order =
        frames_in_order &&
        std::equal(expected[0].begin(), expected[0].end(), x.begin() + 3 * particles * k) &&
        std::equal(expected[1].begin(), expected[1].end(), radius.begin() + particles * k);
  }
  CHECK(frames_in_order);
  return rows;
}

}  // namespace

TEST_CASE("a packed specimen read back from the output file is identical bit for bit",
          "[output]") {
  TempFolder folder;
  for (int dimension : {2, 3}) {
    for (std::size_t n : {std::size_t(0), std::size_t(1), std::size_t(1000)}) {
      const std::string path = folder.file("specimen.h5");
      const auto written = test_specimen(n, dimension);
      {
        fjdem::OutputFile out(path, test_scene(), test_info());
        out.write_specimen(written);
      }
      const auto read = fjdem::read_specimen(path);
      CAPTURE(dimension, n);
      CHECK(read.dimension == written.dimension);
      CHECK(read.shape == written.shape);
      CHECK(same_bits(read.width, written.width));
      CHECK(same_bits(read.depth, written.depth));
      CHECK(same_bits(read.height, written.height));
      CHECK(same_bits(read.porosity, written.porosity));
      CHECK(same_bits(read.coordination, written.coordination));
      CHECK(same_bits(read.locked_in_stress, written.locked_in_stress));
      CHECK(same_bits(read.mean_overlap_ratio, written.mean_overlap_ratio));
      CHECK(read.floaters_removed == written.floaters_removed);
      CHECK(read.seed == written.seed);
      CHECK(read.count() == n);
      CHECK(same_bits(read.x, written.x));
      CHECK(same_bits(read.radius, written.radius));

      H5Reader reader(path);
      CHECK(reader.shape("/specimen/x") == std::vector<hsize_t>{n, hsize_t(dimension)});
      CHECK(reader.shape("/specimen/radius") == std::vector<hsize_t>{n});
    }
  }
}

TEST_CASE("the run's metadata, scene text, overrides and resolved parameters are stored",
          "[output]") {
  TempFolder folder;
  const std::string path = folder.file("meta.h5");
  const auto scene = test_scene();
  { fjdem::OutputFile out(path, scene, test_info()); }

  H5Reader reader(path);
  REQUIRE(reader.file >= 0);
  CHECK(reader.string_attribute("/meta", "version") == std::vector<std::string>{"0.1.0-test"});
  CHECK(reader.string_attribute("/meta", "backend") == std::vector<std::string>{"Serial"});
  CHECK(reader.number_attribute<int>("/meta", "dimension", H5T_NATIVE_INT) == 3);
  CHECK(reader.number_attribute<int>("/meta", "threads", H5T_NATIVE_INT) == 1);
  CHECK(reader.number_attribute<std::uint64_t>("/meta", "seed", H5T_NATIVE_UINT64) == 7);
  const std::string time = reader.string_attribute("/meta", "time").at(0);
  CHECK(time.size() == 20);  // YYYY-MM-DDThh:mm:ssZ
  CHECK(time.back() == 'Z');

  CHECK(reader.shape("/scene/source").empty());  // scalar
  CHECK(reader.strings("/scene/source") == std::vector<std::string>{scene.source_text});
  CHECK(reader.string_attribute("/scene/source", "file") ==
        std::vector<std::string>{scene.source_name});
  CHECK(reader.strings("/scene/overrides") == scene.overrides);

  std::vector<std::string> keys, values;
  for (const auto& [k, v] : fjdem::resolved_parameters(scene)) {
    keys.push_back(k);
    values.push_back(v);
  }
  CHECK(reader.strings("/scene/resolved/keys") == keys);
  CHECK(reader.strings("/scene/resolved/values") == values);
}

TEST_CASE("a scene without overrides stores an empty overrides dataset", "[output]") {
  TempFolder folder;
  const std::string path = folder.file("empty.h5");
  auto scene = test_scene();
  scene.overrides.clear();
  { fjdem::OutputFile out(path, scene, test_info()); }
  H5Reader reader(path);
  CHECK(reader.shape("/scene/overrides") == std::vector<hsize_t>{0});
}

TEST_CASE("table rows appended over several flushes read back complete and in order",
          "[output]") {
  TempFolder folder;
  const std::string path = folder.file("table.h5");
  // 7 + 0 + 1500 + 40 rows: crosses the 1024-row chunk boundary; the last 40 are written by
  // close() without an explicit flush.
  const std::vector<int> batches{7, 0, 1500, 40};
  int rows = 0;
  {
    fjdem::OutputFile out(path, test_scene(), test_info());
    out.define_table("time_series", {"step", "time", "stress"});
    out.define_table("events", {"energy"});
    out.start();
    for (std::size_t b = 0; b < batches.size(); ++b) {
      for (int i = 0; i < batches[b]; ++i, ++rows) {
        out.append_row("time_series", test_row(rows));
        if (rows % 100 == 0) out.append_row("events", {0.25 * rows});
      }
      if (b + 1 < batches.size()) out.flush();
    }
  }
  REQUIRE(rows == 1547);

  H5Reader reader(path);
  REQUIRE(reader.file >= 0);
  CHECK(reader.string_attribute("/time_series", "columns") ==
        std::vector<std::string>{"step", "time", "stress"});
  const auto step = reader.doubles("/time_series/step");
  const auto time = reader.doubles("/time_series/time");
  const auto stress = reader.doubles("/time_series/stress");
  REQUIRE(step.size() == std::size_t(rows));
  REQUIRE(time.size() == std::size_t(rows));
  REQUIRE(stress.size() == std::size_t(rows));
  bool in_order = true;
  for (int i = 0; i < rows; ++i) {
    const auto row = test_row(i);
    in_order = in_order && step[i] == row[0] && time[i] == row[1] && stress[i] == row[2];
  }
  CHECK(in_order);
  const auto energy = reader.doubles("/events/energy");
  REQUIRE(energy.size() == 16);  // rows 0, 100, ..., 1500
  CHECK(energy.back() == 0.25 * 1500);
}

TEST_CASE("particle frames read back as (frames, particles, components)", "[output]") {
  TempFolder folder;
  const std::string path = folder.file("frames.h5");
  const std::size_t particles = 5;
  const int frames = 3;
  {
    fjdem::OutputFile out(path, test_scene(), test_info());
    out.define_frames(particles, {{"x", 3}, {"radius", 1}});
    out.start();
    for (int k = 0; k < frames; ++k) out.append_frame(10 * k, 0.5 * k, test_frame(particles, k));
  }
  H5Reader reader(path);
  REQUIRE(reader.file >= 0);
  CHECK(reader.shape("/frames/step") == std::vector<hsize_t>{frames});
  CHECK(reader.shape("/frames/time") == std::vector<hsize_t>{frames});
  CHECK(reader.shape("/frames/x") == std::vector<hsize_t>{frames, particles, 3});
  CHECK(reader.shape("/frames/radius") == std::vector<hsize_t>{frames, particles});
  CHECK(reader.read<std::int64_t>("/frames/step", H5T_NATIVE_INT64) ==
        std::vector<std::int64_t>{0, 10, 20});
  CHECK(reader.doubles("/frames/time") == std::vector<double>{0.0, 0.5, 1.0});
  std::vector<double> x, radius;
  for (int k = 0; k < frames; ++k) {
    const auto frame = test_frame(particles, k);
    x.insert(x.end(), frame[0].begin(), frame[0].end());
    radius.insert(radius.end(), frame[1].begin(), frame[1].end());
  }
  CHECK(same_bits(reader.doubles("/frames/x"), x));
  CHECK(same_bits(reader.doubles("/frames/radius"), radius));
}

TEST_CASE("declaring after start, wrong row lengths and unknown tables are refused",
          "[output]") {
  TempFolder folder;
  fjdem::OutputFile out(folder.file("misuse.h5"), test_scene(), test_info());
  out.define_table("time_series", {"step", "time", "stress"});
  CHECK_THROWS_AS(out.define_table("time_series", {"a"}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_table("specimen", {"a"}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_table("t", {}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_table("t", {"a", "a"}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_table("a/b", {"a"}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_frames(0, {{"x", 3}}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_frames(4, {{"time", 1}}), fjdem::RuntimeError);
  CHECK_THROWS_WITH(out.append_row("time_series", {1, 2, 3}), Contains("before start()"));

  out.start();
  CHECK_THROWS_WITH(out.define_table("late", {"a"}), Contains("after start()"));
  CHECK_THROWS_AS(out.define_table("late", {"a"}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.define_frames(4, {{"x", 3}}), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.write_specimen(test_specimen(3, 2)), fjdem::RuntimeError);
  CHECK_THROWS_AS(out.start(), fjdem::RuntimeError);
  CHECK_THROWS_WITH(out.append_row("time_series", {1, 2}),
                    Contains("2 values") && Contains("3 columns"));
  CHECK_THROWS_AS(out.append_row("time_series", {1, 2, 3, 4}), fjdem::RuntimeError);
  CHECK_THROWS_WITH(out.append_row("nope", {1}),
                    Contains("no table \"nope\"") && Contains("time_series"));
  CHECK_THROWS_AS(out.append_frame(0, 0.0, {}), fjdem::RuntimeError);
  CHECK_NOTHROW(out.append_row("time_series", {1, 2, 3}));
  CHECK_NOTHROW(out.flush());
  out.close();
  CHECK_NOTHROW(out.close());
  CHECK_THROWS_WITH(out.append_row("time_series", {1, 2, 3}), Contains("closed"));
}

TEST_CASE("frames of the wrong size are refused", "[output]") {
  TempFolder folder;
  fjdem::OutputFile out(folder.file("frames.h5"), test_scene(), test_info());
  out.define_frames(4, {{"x", 3}, {"radius", 1}});
  out.start();
  CHECK_THROWS_AS(out.append_frame(0, 0.0, {std::vector<double>(12)}), fjdem::RuntimeError);
  CHECK_THROWS_WITH(out.append_frame(0, 0.0, {std::vector<double>(12), std::vector<double>(3)}),
                    Contains("\"radius\"") && Contains("expected 4"));
  CHECK_NOTHROW(out.append_frame(0, 0.0, {std::vector<double>(12), std::vector<double>(4)}));
}

TEST_CASE("an output file in a missing folder is refused naming output.file", "[output]") {
  TempFolder folder;
  const std::string path = folder.file("no/such/folder/run.h5");
  CHECK_THROWS_AS(fjdem::OutputFile(path, test_scene(), test_info()), fjdem::InputError);
  CHECK_THROWS_WITH(fjdem::OutputFile(path, test_scene(), test_info()),
                    Contains("output.file") && Contains(path) && Contains("does not exist"));
  CHECK_THROWS_AS(fjdem::OutputFile(folder.path.string(), test_scene(), test_info()),
                  fjdem::InputError);
}

TEST_CASE("read_specimen names the file and what is missing", "[output]") {
  TempFolder folder;
  const std::string missing = folder.file("missing.h5");
  CHECK_THROWS_AS(fjdem::read_specimen(missing), fjdem::InputError);
  CHECK_THROWS_WITH(fjdem::read_specimen(missing), Contains(missing) && Contains("no such file"));

  const std::string text = folder.file("text.h5");
  std::ofstream(text) << "not an HDF5 file\n";
  CHECK_THROWS_WITH(fjdem::read_specimen(text), Contains(text) && Contains("not a readable"));

  const std::string no_specimen = folder.file("no_specimen.h5");
  { fjdem::OutputFile out(no_specimen, test_scene(), test_info()); }
  CHECK_THROWS_WITH(fjdem::read_specimen(no_specimen),
                    Contains(no_specimen) && Contains("no group /specimen"));

  // A specimen whose radius dataset is one particle short of /specimen@count.
  const std::string short_radius = folder.file("short_radius.h5");
  {
    fjdem::OutputFile out(short_radius, test_scene(), test_info());
    out.write_specimen(test_specimen(10, 2));
  }
  {
    hid_t file = H5Fopen(short_radius.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    REQUIRE(file >= 0);
    REQUIRE(H5Ldelete(file, "/specimen/radius", H5P_DEFAULT) >= 0);
    const hsize_t n = 9;
    hid_t space = H5Screate_simple(1, &n, nullptr);
    hid_t dataset = H5Dcreate2(file, "/specimen/radius", H5T_IEEE_F64LE, space, H5P_DEFAULT,
                               H5P_DEFAULT, H5P_DEFAULT);
    std::vector<double> radius(n, 1e-3);
    H5Dwrite(dataset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, radius.data());
    H5Dclose(dataset);
    H5Sclose(space);
    H5Fclose(file);
  }
  CHECK_THROWS_AS(fjdem::read_specimen(short_radius), fjdem::InputError);
  CHECK_THROWS_WITH(fjdem::read_specimen(short_radius),
                    Contains(short_radius) && Contains("/specimen/radius") && Contains("shape"));
}

// The child of fork() touches neither Catch2 nor Kokkos, only the output code; its exit status
// tells the parent when something failed before the kill.
TEST_CASE("a run killed after a flush leaves a readable file with every flushed row",
          "[output][kill]") {
  TempFolder folder;
  const std::string path = folder.file("killed.h5");
  const auto specimen = test_specimen(50, 3);
  std::fflush(nullptr);
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    try {
      fjdem::OutputFile out(path, test_scene(), test_info());
      out.write_specimen(specimen);
      out.define_table("time_series", {"step", "time", "stress"});
      out.define_frames(50, {{"x", 3}, {"radius", 1}});
      out.start();
      for (int i = 0; i < 1000; ++i) {
        out.append_row("time_series", test_row(i));
        if ((i + 1) % 100 == 0) out.flush();
      }
      out.append_frame(0, 0.0, test_frame(50, 0));
      for (int i = 1000; i < 1500; ++i) out.append_row("time_series", test_row(i));
      raise(SIGKILL);
    } catch (...) {
      _exit(3);
    }
    _exit(4);
  }
  int status = 0;
  REQUIRE(waitpid(child, &status, 0) == child);
  INFO("child status " << status << " (exit 3: exception in the child)");
  REQUIRE(WIFSIGNALED(status));
  REQUIRE(WTERMSIG(status) == SIGKILL);

  // Rows 1000..1499 were only buffered in memory: exactly the flushed 1000 are in the file.
  CHECK(check_killed_file(path, 1000) == 1000);
  const auto read = fjdem::read_specimen(path);
  CHECK(same_bits(read.x, specimen.x));
  CHECK(same_bits(read.radius, specimen.radius));
  CHECK(read.seed == specimen.seed);
}

TEST_CASE("a run killed at any moment of writing leaves a readable file", "[output][kill]") {
  // The child appends and flushes as fast as it can; the parent kills it at moments spread
  // over its writing, so that some kills land inside H5Dset_extent, H5Dwrite or H5Fflush.
  for (int delay_us : {0, 300, 1000, 3000, 10000, 30000}) {
    TempFolder folder;
    const std::string path = folder.file("killed.h5");
    int ready[2];
    REQUIRE(pipe(ready) == 0);
    std::fflush(nullptr);
    const pid_t child = fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      close(ready[0]);
      try {
        fjdem::OutputFile out(path, test_scene(), test_info());
        out.write_specimen(test_specimen(50, 3));
        out.define_table("time_series", {"step", "time", "stress"});
        out.define_frames(50, {{"x", 3}, {"radius", 1}});
        out.start();
        int frames = 0;
        for (int i = 0; i < 2000000; ++i) {
          out.append_row("time_series", test_row(i));
          if ((i + 1) % 10 == 0) out.flush();
          if (i % 100 == 0) out.append_frame(i, 1e-3 * i, test_frame(50, frames++));
          if (i + 1 == 1000 && write(ready[1], "r", 1) != 1) _exit(5);
        }
      } catch (...) {
        _exit(3);
      }
      _exit(4);
    }
    close(ready[1]);
    char byte = 0;
    const bool got_ready = read(ready[0], &byte, 1) == 1;
    std::this_thread::sleep_for(std::chrono::microseconds(delay_us));
    kill(child, SIGKILL);
    close(ready[0]);
    int status = 0;
    REQUIRE(waitpid(child, &status, 0) == child);
    CAPTURE(delay_us, status);
    REQUIRE(got_ready);
    REQUIRE(WIFSIGNALED(status));

    const std::size_t rows = check_killed_file(path, 1000);
    CAPTURE(rows);
    CHECK(fjdem::read_specimen(path).count() == 50);
  }
}
