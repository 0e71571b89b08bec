// Checkpoint, restart and faults, driving the fjdem binary as a user (or a batch system) would:
// kill -9 mid-way and restart, SIGTERM, damaged checkpoints, a NaN planted in a checkpoint,
// unwritable output paths.
#include <catch2/catch.hpp>

#include <hdf5.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <thread>

#include "core/ae_record.hpp"
#include "io/checkpoint.hpp"
#include "tests/support.hpp"

namespace fs = std::filesystem;
using fjdem::testing::read_column;
using fjdem::testing::run_command;

namespace {

const std::string kScene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml";

// A short loading of the small bonded specimen: its first cracks form after 0.13 % axial
// strain, so 0.3 % gives a few thousand steps with cracks, in about a second.
std::string loading(const fs::path& specimen) {
  return " --quiet --set specimen.load_from='\"" + specimen.string() + "\"' --set loading.max_axial_strain=0.003";
}

// The small specimen, packed once per test with shortened packing stages.
fs::path packed_specimen(const std::string& name, const std::string& scene = kScene) {
  const fs::path out = fjdem::testing::scratch(name);
  const auto r = run_command(std::string(FJDEM_BINARY) + " pack " + scene + " --quiet --output " + out.string() +
                             " --set specimen.expansion_steps=1000 --set specimen.max_relax_steps=6000");
  REQUIRE(r.code == 0);
  return out;
}

fjdem::testing::CommandResult fjdem_run(const std::string& args, const std::string& scene = kScene) {
  return run_command(std::string(FJDEM_BINARY) + " run " + scene + " " + args);
}

// fjdem started in the background (exec'd, so that the pid is fjdem's own).
struct Background {
  pid_t pid = -1;
  fs::path log;
  explicit Background(const std::string& args, const std::string& scene = kScene)
      : log(fjdem::testing::scratch("background.log")) {
    const std::string command = "exec " + std::string(FJDEM_BINARY) + " run " + scene + " " + args + " > " +
                                log.string() + " 2>&1";
    pid = fork();
    if (pid == 0) {
      execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
  }
  int wait_status() {
    int status = 0;
    waitpid(pid, &status, 0);
    return status;
  }
  std::string output() const {
    std::ifstream in(log);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }
};

bool wait_for(const fs::path& path, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!fs::exists(path)) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

// Runs fjdem with checkpoints every 400 steps in the background, kills it with SIGKILL once it
// has written `checkpoints` of them and `after_ms` more have passed, and restarts it from the
// last one. Each checkpoint replaces the last by a rename, so a new inode is a new checkpoint.
// `restored`, when given, receives a copy of the checkpoint the run restarts from.
fjdem::testing::CommandResult kill_and_restart(const std::string& args, const fs::path& out, const fs::path& checkpoint,
                                               size_t checkpoints, int after_ms, const std::string& scene = kScene,
                                               const fs::path& restored = {}) {
  const std::string with_checkpoints = args + " --set checkpoint.interval_steps=400";
  Background run(with_checkpoints + " --output " + out.string(), scene);
  REQUIRE(wait_for(checkpoint, 120));
  std::vector<ino_t> seen;
  for (int k = 0; k < 200000 && seen.size() < checkpoints; ++k) {
    struct stat info;
    if (stat(checkpoint.c_str(), &info) == 0 && (seen.empty() || seen.back() != info.st_ino)) seen.push_back(info.st_ino);
    if (seen.size() < checkpoints) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(after_ms));
  kill(run.pid, SIGKILL);
  const int status = run.wait_status();
  if (!(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)) WARN("the run ended before the kill: " << run.output());
  if (!restored.empty()) fs::copy_file(checkpoint, restored, fs::copy_options::overwrite_existing);
  return fjdem_run(with_checkpoints + " --restart " + checkpoint.string(), scene);
}

// Every column of the tables that carry results, and the particle frames, equal to the bit.
void require_same_results(const fs::path& a, const fs::path& b) {
  for (const std::string& column : {"step", "time", "axial_strain", "lateral_strain", "axial_stress",
                                    "deviator_stress", "bonds_intact", "tension_cracks", "kinetic_energy",
                                    "elastic_energy", "damping_dissipation", "wall_work", "unbalanced_ratio"}) {
    INFO("time_series/" << column);
    const auto left = read_column(a.string(), "/time_series/" + column);
    REQUIRE(left.size() > 10);
    CHECK(left == read_column(b.string(), "/time_series/" + column));
  }
  for (const std::string& column : {"step", "type", "x", "y", "first", "second", "element"}) {
    INFO("cracks/" << column);
    CHECK(read_column(a.string(), "/cracks/" + column) == read_column(b.string(), "/cracks/" + column));
  }
  CHECK(read_column(a.string(), "/frames/time") == read_column(b.string(), "/frames/time"));
}

// A double written into a dataset of a file, in place.
void plant(const fs::path& file, const std::string& dataset, hsize_t row, hsize_t column, double value) {
  const hid_t f = H5Fopen(file.string().c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  REQUIRE(f >= 0);
  const hid_t set = H5Dopen2(f, dataset.c_str(), H5P_DEFAULT);
  REQUIRE(set >= 0);
  const hid_t space = H5Dget_space(set);
  const hsize_t start[2] = {row, column}, count[2] = {1, 1};
  H5Sselect_hyperslab(space, H5S_SELECT_SET, start, nullptr, count, nullptr);
  const hid_t one = H5Screate_simple(2, count, nullptr);
  REQUIRE(H5Dwrite(set, H5T_NATIVE_DOUBLE, one, space, H5P_DEFAULT, &value) >= 0);
  H5Sclose(one);
  H5Sclose(space);
  H5Dclose(set);
  H5Fclose(f);
}

bool opens_closed(const fs::path& file) {  // closed properly: a plain read-only open works
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fopen(file.string().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return false;
  H5Fclose(f);
  return true;
}

}  // namespace

TEST_CASE("a run killed with SIGKILL and restarted from its checkpoint gives the uninterrupted run's results to the "
          "bit; SIGTERM checkpoints, closes the output and exits 143",
          "[checkpoint][signals]") {
  const fs::path specimen = packed_specimen("restart_specimen.h5");
  const std::string args = loading(specimen);
  const fs::path reference = fjdem::testing::scratch("uninterrupted.h5");
  REQUIRE(fjdem_run(args + " --output " + reference.string()).code == 0);

  {  // kill -9 mid-way
    const fs::path out = fjdem::testing::scratch("killed.h5"), checkpoint = fjdem::testing::scratch("killed.ckpt.h5");
    // Killed 300 ms after its first checkpoint: rows and frames written after it must be dropped.
    const auto r = kill_and_restart(args, out, checkpoint, 1, 300);
    INFO(r.output);
    REQUIRE(r.code == 0);
    CHECK_THAT(r.output, Catch::Contains("restarted from step"));
    // Serial and OpenMP alike: the engine sums in a fixed order, so the restarted run takes the
    // same steps with the same operations.
    require_same_results(reference, out);
  }

  {  // SIGTERM
    const fs::path out = fjdem::testing::scratch("terminated.h5"), checkpoint = fjdem::testing::scratch("terminated.ckpt.h5");
    Background run(args + " --output " + out.string());
    REQUIRE(wait_for(out, 120));  // created after the signal handlers are in place
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    kill(run.pid, SIGTERM);
    const int status = run.wait_status();
    const std::string said = run.output();
    INFO(said);
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
      WARN("the run ended before SIGTERM came");
    } else {
      REQUIRE(WIFEXITED(status));
      CHECK(WEXITSTATUS(status) == 143);
      CHECK_THAT(said, Catch::Contains("stopped by SIGTERM at step") && Catch::Contains(checkpoint.string()));
      CHECK(opens_closed(out));
      CHECK(read_column(out.string(), "/frames/time").size() >= 1);  // the first frame at least
      const auto r = fjdem_run(args + " --restart " + checkpoint.string());
      INFO(r.output);
      REQUIRE(r.code == 0);
      require_same_results(reference, out);
    }
  }
}

TEST_CASE("with acoustic emission on, a run killed with SIGKILL and restarted gives the uninterrupted run's catalogue "
          "to the bit, events open at the checkpoint included; the checkpoint holds only the event slots in use",
          "[checkpoint][ae]") {
  const fs::path specimen = packed_specimen("restart_ae_specimen.h5");
  // Loaded to 0.8 % axial strain: cracks from about step 3,600 of 7,700 (0.37 %).
  const std::string without_ae = " --quiet --set specimen.load_from='\"" + specimen.string() +
                                 "\"' --set loading.max_axial_strain=0.008 --set output.frame_interval=1000";
  const std::string args = without_ae + " --set acoustic_emission.enabled=true";
  const fs::path reference = fjdem::testing::scratch("uninterrupted_ae.h5");
  REQUIRE(fjdem_run(args + " --output " + reference.string()).code == 0);
  const auto events = read_column(reference.string(), "/ae_events/id");
  REQUIRE(events.size() > 5);  // enough events that some are open at a checkpoint

  const fs::path out = fjdem::testing::scratch("killed_ae.h5"), checkpoint = fjdem::testing::scratch("killed_ae.ckpt.h5");
  const fs::path restored = fjdem::testing::scratch("restored_ae.ckpt.h5");
  // Killed at its 13th checkpoint, that of step 4,800: cracks have begun and events are open.
  const auto r = kill_and_restart(args, out, checkpoint, 13, 0, kScene, restored);
  INFO(r.output);
  REQUIRE(r.code == 0);

  {  // one row per event slot in use (open, or closed and not yet drained), not per slot of event_capacity
    const std::string store = "/simulation/acoustic_emission/";
    const auto counters = read_column(restored.string(), store + "counters");  // active, finished, free, ...
    const auto open = static_cast<std::size_t>(counters[0]), held = open + static_cast<std::size_t>(counters[1]);
    CHECK(open > 0);
    CHECK(read_column(restored.string(), store + "active_list").size() == open);
    CHECK(read_column(restored.string(), store + "id").size() == held);
    const auto sources = read_column(restored.string(), store + "source").size();  // held x sources per slot
    CHECK(sources % held == 0);
    CHECK(sources / held >= static_cast<std::size_t>(fjdem::kAeInitialSources));
    CHECK(read_column(restored.string(), store + "reference_force").size() ==
          sources * fjdem::kAeMaxPartners<2> * 2);
    // The same run without acoustic emission takes the same steps (AE only observes), so its
    // checkpoint of step 4,800 differs by the event store and the catalogue alone. At capacity
    // (1,024 slots of 10 kB) the store made the checkpoint 25 times larger.
    const fs::path plain = fjdem::testing::scratch("plain.h5");
    REQUIRE(fjdem_run(without_ae + " --set checkpoint.interval_steps=4800 --output " + plain.string()).code == 0);
    const auto plain_checkpoint = fs::path(plain).replace_extension(".ckpt.h5");
    CHECK(fs::file_size(restored) < 2 * fs::file_size(plain_checkpoint));
  }
  CHECK_THAT(r.output, Catch::Contains("restarted from step"));
  require_same_results(reference, out);
  for (const std::string& column : {"id", "first_step", "peak_step", "last_crack_step", "m0", "m_xx", "m_xy", "m_yy",
                                    "r_value", "source_particles", "tension_cracks", "shear_cracks", "damage_stage"}) {
    INFO("ae_events/" << column);
    CHECK(read_column(reference.string(), "/ae_events/" + column) == read_column(out.string(), "/ae_events/" + column));
  }
  // The XDMF file of the restarted run lists the frames from before the checkpoint too.
  auto text_of = [](const fs::path& path) {
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    std::string s = text.str();
    const std::string name = path.stem().string() + ".h5";
    for (auto at = s.find(name); at != std::string::npos; at = s.find(name)) s.replace(at, name.size(), "RUN.h5");
    return s;
  };
  const std::string xdmf = text_of(fs::path(reference).replace_extension(".xmf"));
  CHECK(std::count(xdmf.begin(), xdmf.end(), '\n') > 100);
  CHECK(xdmf == text_of(fs::path(out).replace_extension(".xmf")));
}

TEST_CASE("with the membrane and the virtual DIC on, a run killed with SIGKILL and restarted gives the uninterrupted "
          "run's membrane, DIC series and DIC frames to the bit",
          "[checkpoint][membrane]") {
  // 3D: a triaxial test in the membrane, DIC on its nodes; 2D: the same in a 2D membrane, DIC
  // on a grid of particle windows. Both confine for about 500 steps, then load with a DIC
  // evaluation every 100 steps; the kill falls in the loading stage, after the 4th checkpoint.
  const std::string membrane_3d = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_membrane_3d.toml";
  const std::string triaxial_2d = " --set loading.mode='\"triaxial\"' --set loading.confining_stress=1e6"
                                  " --set loading.lateral='\"membrane\"' --set membrane.enabled=true"
                                  " --set dic.enabled=true --set loading.max_axial_strain=0.006";
  struct Case {
    std::string name, scene, extra;
  };
  for (const Case& c : {Case{"3d", membrane_3d, " --set loading.max_axial_strain=0.003"}, Case{"2d", kScene, triaxial_2d}}) {
    SECTION(c.name) {
      const fs::path specimen = packed_specimen("restart_membrane_" + c.name + "_specimen.h5", c.scene);
      const std::string args = " --quiet --set specimen.load_from='\"" + specimen.string() + "\"'" + c.extra;
      const fs::path reference = fjdem::testing::scratch("uninterrupted_membrane_" + c.name + ".h5");
      REQUIRE(fjdem_run(args + " --output " + reference.string(), c.scene).code == 0);
      REQUIRE(read_column(reference.string(), "/dic/step").size() > 10);

      const fs::path out = fjdem::testing::scratch("killed_membrane_" + c.name + ".h5");
      const fs::path checkpoint = fjdem::testing::scratch("killed_membrane_" + c.name + ".ckpt.h5");
      const auto r = kill_and_restart(args, out, checkpoint, 4, 0, c.scene);
      INFO(r.output);
      REQUIRE(r.code == 0);
      CHECK_THAT(r.output, Catch::Contains("restarted from step"));
      require_same_results(reference, out);
      for (const std::string& dataset :
           {"/membrane/contact_pressure", "/membrane/cross_section", "/membrane/lateral_area", "/membrane/rebuilds",
            "/dic/step", "/dic/deviation", "/dic/frame", "/dic_frames/x", "/dic_frames/u", "/dic_frames/strain",
            "/dic_cells/corners", "/dic_stages/deviation_to"}) {
        INFO(dataset);
        const auto expected = read_column(reference.string(), dataset);
        REQUIRE(!expected.empty());
        CHECK(expected == read_column(out.string(), dataset));
      }
    }
  }
}

TEST_CASE("a checkpoint written with one OpenMP thread restarts with two", "[checkpoint]") {
  // The default skin comes from the mean radius, summed in index order on every thread count; a
  // reduction's rounding would make the checkpoint's skin differ in its last bits and the restart
  // refuse it. (On a Serial build the thread count changes nothing, and the test passes there too.)
  const fs::path specimen = packed_specimen("threads_specimen.h5");
  const fs::path out = fjdem::testing::scratch("threads.h5"), checkpoint = fjdem::testing::scratch("threads.ckpt.h5");
  const std::string args = loading(specimen) + " --set checkpoint.interval_steps=400";
  const std::string run = std::string(FJDEM_BINARY) + " run " + kScene + " " + args;
  const auto first = run_command("OMP_NUM_THREADS=1 " + run + " --output " + out.string());
  INFO(first.output);
  REQUIRE(first.code == 0);
  REQUIRE(fs::exists(checkpoint));
  const auto again = run_command("OMP_NUM_THREADS=2 " + run + " --restart " + checkpoint.string());
  INFO(again.output);
  CHECK(again.code == 0);
  CHECK_THAT(again.output, Catch::Contains("restarted from step"));
}

TEST_CASE("damaged checkpoints are refused with exit 2; a NaN planted in one is reported with particle and step",
          "[checkpoint][faults]") {
  const fs::path specimen = packed_specimen("damaged_specimen.h5");
  const fs::path out = fjdem::testing::scratch("damaged.h5"), checkpoint = fjdem::testing::scratch("damaged.ckpt.h5");
  const std::string args = " --quiet --set specimen.load_from='\"" + specimen.string() +
                           "\"' --set loading.max_axial_strain=0.0008 --set checkpoint.interval_steps=300";
  REQUIRE(fjdem_run(args + " --output " + out.string()).code == 0);
  REQUIRE(fs::exists(checkpoint));
  const auto size = fs::file_size(checkpoint);
  const fs::path copy = fjdem::testing::scratch("copy.ckpt.h5");

  fs::copy_file(checkpoint, copy, fs::copy_options::overwrite_existing);
  fs::resize_file(copy, size - 1000);
  auto r = fjdem_run(args + " --restart " + copy.string());
  CHECK(r.code == 2);
  CHECK_THAT(r.output, Catch::Contains(copy.string()) && Catch::Contains("truncated"));

  fs::copy_file(checkpoint, copy, fs::copy_options::overwrite_existing);
  {
    std::fstream f(copy, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size / 2));
    f.put('\x7f');
  }
  r = fjdem_run(args + " --restart " + copy.string());
  CHECK(r.code == 2);
  CHECK_THAT(r.output, Catch::Contains(copy.string()) && Catch::Contains("checksum mismatch"));

  // A NaN position for particle 17, sealed again as if the writer had saved it.
  fs::copy_file(checkpoint, copy, fs::copy_options::overwrite_existing);
  plant(copy, "/simulation/particles/x", 17, 0, std::numeric_limits<double>::quiet_NaN());
  fjdem::seal_checkpoint(copy.string());
  r = fjdem_run(args + " --restart " + copy.string());
  INFO(r.output);
  CHECK(r.code == 2);
  CHECK_THAT(r.output, Catch::Contains("particle 17") && Catch::Contains("position x is not finite") &&
                           Catch::Contains("at step 600 ") && Catch::Contains("the last checkpoint"));
  // What a fault leaves: a readable output and the checkpoint it stopped after.
  CHECK(opens_closed(out));
  CHECK_NOTHROW(fjdem::CheckpointReader(checkpoint.string()));
}

TEST_CASE("an unwritable output or checkpoint path, or a full disk, exits 2 before any step, leaving no file",
          "[faults][cli]") {
  // The default 2D specimen (7,300 disks) packs for minutes: an answer within seconds comes from
  // the check at the start.
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/ucs_2d_redbed.toml";
  const fs::path folder = fjdem::testing::scratch("no_such_folder");
  auto timed = [&](const std::string& args) {
    const auto start = std::chrono::steady_clock::now();
    auto r = run_command(std::string(FJDEM_BINARY) + " run " + scene + " --quiet " + args);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    CHECK(seconds < 30);
    return r;
  };
  auto r = timed("--output " + (folder / "run.h5").string());
  CHECK(r.code == 2);
  CHECK_THAT(r.output, Catch::Contains(folder.string()) && Catch::Contains("does not exist"));

  const fs::path out = fjdem::testing::scratch("unwritten.h5");
  r = timed("--output " + out.string() + " --set checkpoint.file='\"" + (folder / "c.h5").string() + "\"'");
  CHECK(r.code == 2);
  CHECK_THAT(r.output, Catch::Contains("checkpoint.file") && Catch::Contains("does not exist"));
  CHECK_FALSE(fs::exists(out));

  // A frame every step of a loading at a crawl: petabytes, more than any disk has free.
  r = timed("--output " + out.string() + " --set output.frame_interval=1 --set loading.platen_speed=1e-9"
            " --set loading.platen_control='\"constant\"'");
  CHECK(r.code == 2);
  CHECK_THAT(r.output, Catch::Contains(out.string()) && Catch::Contains("MB are free"));
  CHECK_FALSE(fs::exists(out));
}
