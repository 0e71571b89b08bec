// Bad input the parser's ranges cannot see, run as a user would: `fjdem check` and `fjdem run`
// refuse it with the same one-line message, exit 2, before any file or folder is made.
#include <catch2/catch.hpp>

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tests/support.hpp"

namespace fs = std::filesystem;

namespace {

using Result = fjdem::testing::CommandResult;

// An empty folder of its own for each command, so that "nothing written" is "still empty".
fs::path empty_folder(const std::string& name) {
  const fs::path dir = fjdem::testing::scratch("refusals") / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

Result run_in(const fs::path& dir, const std::string& args) {
  return fjdem::testing::run_command("cd " + dir.string() + " && " + FJDEM_BINARY + " " + args);
}

bool empty(const fs::path& dir) { return fs::is_empty(dir); }

fs::path write(const std::string& name, const std::string& text) {
  const fs::path p = fjdem::testing::scratch("refusals_inputs") / name;
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
  return p;
}

// Small enough that a run that wrongly went on would pack in a second.
const std::string k2d =
    "dimension = 2\n[specimen]\nwidth = 0.008\nheight = 0.016\nexpansion_steps = 200\nmax_relax_steps = 200\n"
    "[flat_joint]\nenabled = true\n[loading]\nmode = \"uniaxial\"\n";
const std::string k3d =
    "dimension = 3\n[specimen]\nshape = \"cylinder\"\nwidth = 0.01\nheight = 0.02\nmean_radius = 0.8e-3\n"
    "expansion_steps = 200\nmax_relax_steps = 200\n[loading]\nmode = \"uniaxial\"\n";

struct Refusal {
  std::string what;                // the case
  std::string args;                // scene and options after `check` / `run -q`
  std::vector<std::string> names;  // what the message must name
};

}  // namespace

TEST_CASE("check and run refuse scenes across keys with the same one-line message before any file", "[cli][refusals]") {
  const fs::path scene2 = write("base2.toml", k2d), scene3 = write("base3.toml", k3d);
  const fs::path text_file = write("not_hdf5.h5", "plain text\n");
  const fs::path folder = fjdem::testing::scratch("refusals_a_folder");
  fs::create_directories(folder);
  const fs::path fifo = fjdem::testing::scratch("refusals_fifo");
  fs::remove(fifo);
  REQUIRE(mkfifo(fifo.c_str(), 0600) == 0);
  const std::vector<Refusal> cases = {
      {"a fixed time step above the estimated critical one", scene2.string() + " --set time.dt=1e-3",
       {"--set: time.dt = 0.001", "estimated", "time.force_dt"}},
      {"a 2D DIC grid wider than the specimen", scene2.string() + " --set dic.enabled=true --set dic.spacing=0.5",
       {"dic.spacing = 0.5", "width and height"}},
      {"a membrane much finer than the particles",
       scene3.string() + " --set membrane.enabled=true --set loading.lateral=membrane --set membrane.edge_length=1e-5",
       {"membrane.edge_length = 1e-05", "facets"}},
      {"a Brazilian disc with a membrane",
       scene2.string() + " --set loading.mode=brazilian --set membrane.enabled=true --set loading.lateral=membrane",
       {"membrane.enabled", "loading.mode = \"brazilian\""}},
      {"a 3D Brazilian disc with virtual DIC", scene3.string() + " --set loading.mode=brazilian --set dic.enabled=true",
       {"dic.enabled", "loading.mode = \"brazilian\""}},
      {"far too many particles", scene2.string() + " --set specimen.mean_radius=1e-300",
       {"specimen.mean_radius", "5e7"}},
      {"a specimen file that is a folder", scene2.string() + " --set specimen.load_from=\"" + folder.string() + "\"",
       {"specimen.load_from", folder.string(), "folder"}},
      {"a specimen file that is not HDF5", scene2.string() + " --set specimen.load_from=\"" + text_file.string() + "\"",
       {"specimen.load_from", text_file.string(), "not a readable HDF5 file"}},
      {"a scene that is a folder", folder.string(), {folder.string(), "folder"}},
      {"a scene that is a FIFO", fifo.string(), {fifo.string(), "FIFO"}},
      {"a scene that is a device", "/dev/null", {"/dev/null", "device"}},
      {"a fragment that is a folder", scene2.string() + " --set-file " + folder.string(), {folder.string(), "fragment"}},
  };
  for (const Refusal& c : cases) {
    INFO(c.what);
    const fs::path checked = empty_folder("check"), ran = empty_folder("run");
    const Result check = run_in(checked, "check " + c.args);
    const Result run = run_in(ran, "run -q " + c.args);
    INFO(check.output);
    INFO(run.output);
    CHECK(check.code == 2);
    CHECK(run.code == 2);
    CHECK(check.output == run.output);
    CHECK(std::count(run.output.begin(), run.output.end(), '\n') == 1);
    CHECK(run.output.rfind("fjdem: error: ", 0) == 0);
    for (const std::string& name : c.names) CHECK(run.output.find(name) != std::string::npos);
    CHECK(empty(checked));
    CHECK(empty(ran));
  }
  fs::remove(fifo);
}

TEST_CASE("a series checks every value before it packs the specimen", "[cli][refusals]") {
  const fs::path scene = write("series.toml", k2d);
  const fs::path dir = empty_folder("series");
  const Result r = run_in(dir, "run -q " + scene.string() + " --series loading.confining_stress=1e6,-3e6");
  INFO(r.output);
  CHECK(r.code == 2);
  CHECK(r.output.find("--series: loading.confining_stress = -3") != std::string::npos);
  CHECK(empty(dir));
}

TEST_CASE("a misspelt command or option is named with what is allowed", "[cli][refusals]") {
  const fs::path scene = write("spelling.toml", k2d);
  Result r = run_in(empty_folder("spelling"), "rnu " + scene.string());
  CHECK(r.code == 2);
  CHECK(r.output == "fjdem: error: unknown command \"rnu\"; allowed: run, pack, check, ae, export, calibrate, report\n");
  r = run_in(empty_folder("spelling"), "run " + scene.string() + " --sett loading.mode=none");
  CHECK(r.code == 2);
  CHECK(r.output.find("fjdem run: unknown option --sett; allowed: ") == std::string("fjdem: error: ").size());
  CHECK(r.output.find("--set, --set-file") != std::string::npos);
}

TEST_CASE("a calibration whose specimen file is missing makes no folder", "[cli][refusals][calibration]") {
  const fs::path scene = write("calibrated.toml", k2d);
  const fs::path dir = empty_folder("calibration");
  std::ofstream(dir / "targets.toml") << "scene = \"" << scene.string() << "\"\n[targets]\nucs = 8.9e6\n"
                                      << "[[free]]\nkey = \"flat_joint.tensile_strength\"\nmin = 1e6\nmax = 1e8\n"
                                      << "[specimen]\nfull = \"missing.h5\"\n";
  const Result r = run_in(dir, "calibrate --quiet targets.toml");
  INFO(r.output);
  CHECK(r.code == 2);
  CHECK(r.output.find("missing.h5") != std::string::npos);
  CHECK(std::vector<fs::path>(fs::directory_iterator(dir), fs::directory_iterator()) ==
        std::vector<fs::path>{dir / "targets.toml"});
}
