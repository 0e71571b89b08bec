// Kills at the worst moments, chosen from the writer's own progress (tests/support/kill_shim.c):
// inside the flushes of the output, right after a restart reopened it, while a checkpoint is
// being renamed, and twice in a row. Every restart must go on to the uninterrupted run's output,
// every dataset and the XDMF text to the bit (docs/checkpoint.md, Guarantees).
#include <catch2/catch.hpp>

#include <hdf5.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support.hpp"

namespace fs = std::filesystem;
using fjdem::testing::run_command;

namespace {

const std::string kScene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";

// A 2D run with acoustic emission, frames and checkpoints, about 400 cracks and 80 events in a
// second or two; its specimen packed once.
struct KillRun {
  fs::path dir = fjdem::testing::scratch("kill");
  std::string args;

  KillRun() {
    fs::create_directories(dir);
    const fs::path specimen = dir / "specimen.h5";
    const auto r = run_command(std::string(FJDEM_BINARY) + " pack " + kScene + " --quiet --output " +
                               specimen.string() + " --set specimen.expansion_steps=1000 --set specimen.max_relax_steps=6000");
    REQUIRE(r.code == 0);
    args = " --quiet --set specimen.load_from='\"" + specimen.string() +
           "\"' --set loading.max_axial_strain=0.008 --set acoustic_emission.enabled=true"
           " --set output.frame_interval=400 --set checkpoint.interval_steps=1000";
  }

  // `fjdem run` writing NAME.h5 in the folder; `kill` are the shim's settings ("" = none).
  int run(const std::string& name, const std::string& kill, bool restart = false) const {
    const std::string preload = kill.empty() ? "" : "LD_PRELOAD=" + std::string(FJDEM_KILL_SHIM) + " " + kill + " ";
    const std::string restart_from = restart ? " --restart " + (dir / (name + ".ckpt.h5")).string() : "";
    // A restart reading torn metadata of the output could retry it for ever (SWMR): bounded.
    const auto r = run_command("cd " + dir.string() + " && timeout 120 env " + preload + FJDEM_BINARY + " run " + kScene + args +
                               " --output " + name + ".h5" + restart_from);
    last_output = r.output;
    return r.code;
  }

  void clear(const std::string& name) const {
    for (const char* end : {".h5", ".xmf", ".ckpt.h5", ".ckpt.output.h5", "_surface.xmf"}) fs::remove(dir / (name + end));
  }

  mutable std::string last_output;
};

// Every dataset of a file (but /meta, which holds the creation time) as its raw bytes.
std::map<std::string, std::string> datasets(const fs::path& path) {
  std::map<std::string, std::string> out;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  REQUIRE(file >= 0);
  auto visit = [](hid_t group, const char* name, const H5O_info_t* info, void* data) -> herr_t {
    if (info->type != H5O_TYPE_DATASET || std::string(name).rfind("meta", 0) == 0) return 0;
    const hid_t set = H5Dopen2(group, name, H5P_DEFAULT);
    const hid_t type = H5Dget_type(set);
    const hid_t native = H5Tget_native_type(type, H5T_DIR_DEFAULT);
    const hid_t space = H5Dget_space(set);
    const hssize_t n = H5Sget_simple_extent_npoints(space);
    std::string bytes = std::to_string(n) + ":";
    if (H5Tget_class(type) != H5T_STRING && n > 0) {
      std::string values(static_cast<std::size_t>(n) * H5Tget_size(native), '\0');
      H5Dread(set, native, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
      bytes += values;
    }
    (*static_cast<std::map<std::string, std::string>*>(data))[name] = bytes;
    H5Sclose(space);
    H5Tclose(native);
    H5Tclose(type);
    H5Dclose(set);
    return 0;
  };
  H5Ovisit(file, H5_INDEX_NAME, H5_ITER_NATIVE, visit, &out);
  H5Fclose(file);
  return out;
}

std::string xdmf_text(const fs::path& path, const std::string& name) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return std::regex_replace(text.str(), std::regex(name + "\\.h5"), "RUN.h5");
}

// SIGKILL: the shell reports 128 + 9, or the command did not exit at all.
bool killed(int code) { return code == 137 || code == -1; }

long count_in(const fs::path& file) {
  std::ifstream in(file);
  long n = 0;
  in >> n;
  return n;
}

}  // namespace

TEST_CASE("a run killed inside a flush, after a restart reopened its output or while renaming a checkpoint, "
          "restarts to the uninterrupted run's output to the bit",
          "[checkpoint][kill]") {
  const KillRun k;
  // The uninterrupted run, counting its writes to the output to choose moments from.
  k.clear("reference");
  REQUIRE(k.run("reference", "FJDEM_KILL_FILE=/reference.h5 FJDEM_KILL_COUNT=" + (k.dir / "writes").string()) == 0);
  const long writes = count_in(k.dir / "writes");
  REQUIRE(writes > 100);
  const auto reference = datasets(k.dir / "reference.h5");
  const std::string reference_xdmf = xdmf_text(k.dir / "reference.xmf", "reference");
  REQUIRE(reference.count("ae_events/id") == 1);
  REQUIRE(reference.at("ae_events/id") != "0:");  // the catalogue is not empty

  auto same_as_reference = [&](const std::string& name) {
    const auto got = datasets(k.dir / (name + ".h5"));
    CHECK(got.size() == reference.size());
    for (const auto& [dataset, bytes] : reference) {
      INFO(dataset);
      CHECK(got.count(dataset) == 1);
      if (got.count(dataset)) CHECK(got.at(dataset) == bytes);
    }
    CHECK(xdmf_text(k.dir / (name + ".xmf"), name) == reference_xdmf);
  };
  // A restart of a killed run: goes on from its checkpoint (or starts again if it had none).
  auto finish = [&](const std::string& name) {
    const bool has_checkpoint = fs::exists(k.dir / (name + ".ckpt.h5"));
    const int code = k.run(name, "", has_checkpoint);
    INFO(k.last_output);
    REQUIRE(code == 0);
    same_as_reference(name);
  };

  // Inside a flush: the write it was doing cut in half, at moments spread over the run.
  for (const long at : {writes / 7, 2 * writes / 7, 3 * writes / 7, 4 * writes / 7, 5 * writes / 7, 6 * writes / 7}) {
    INFO("killed at write " << at << " of " << writes);
    k.clear("flush");
    CHECK(killed(k.run("flush", "FJDEM_KILL_FILE=/flush.h5 FJDEM_KILL_AT_WRITE=" + std::to_string(at))));
    finish("flush");
  }
  {
    INFO("killed inside a flush, then again right after each of two restarts reopened the output");
    k.clear("twice");
    CHECK(killed(k.run("twice", "FJDEM_KILL_FILE=/twice.h5 FJDEM_KILL_AT_WRITE=" + std::to_string(writes / 2))));
    for (const int at : {1, 2}) {  // the first writes of a reopened file mark it open for writing
      INFO("after the restart, write " << at);
      CHECK(killed(k.run("twice", "FJDEM_KILL_FILE=/twice.h5 FJDEM_KILL_AT_WRITE=" + std::to_string(at), true)));
    }
    finish("twice");
  }
  {
    INFO("killed while the second checkpoint is renamed into place");
    k.clear("rename");
    CHECK(killed(k.run("rename", "FJDEM_KILL_AT_RENAME=rename.ckpt.h5 FJDEM_KILL_AT_RENAME_COUNT=2")));
    finish("rename");
  }
}
