// The fjdem command line: parses, builds a run from the scene and runs it. No physics here.
#include <CLI/CLI.hpp>
#include <Kokkos_Core.hpp>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>

#include "core/errors.hpp"
#include "core/laboratory.hpp"
#include "core/packing.hpp"
#include "core/scene.hpp"

namespace {

void print_check(const fjdem::Scene& scene) {
  const auto radii = fjdem::draw_radii(scene);
  std::printf("scene %s is valid\n", scene.source_name.c_str());
  std::printf("  dimension %d, specimen %s, %zu particles, loading %s\n", scene.dimension,
              scene.specimen.shape.c_str(), radii.size(), scene.loading.mode.c_str());
  for (const auto& [key, value] : fjdem::resolved_parameters(scene)) std::printf("  %s = %s\n", key.c_str(), value.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"fjdem: flat-joint discrete element model of rock (Kokkos)"};
  app.set_version_flag("--version", std::string("fjdem ") + FJDEM_VERSION);
  app.require_subcommand(1);

  std::string scene_path, output;
  std::vector<std::string> overrides;
  bool quiet = false;
  auto add_common = [&](CLI::App* cmd) {
    cmd->add_option("scene", scene_path, "scene file (TOML)")->required();
    cmd->add_option("--set", overrides, "override a scene key: --set loading.confining_stress=3e6");
  };
  auto* run = app.add_subcommand("run", "pack (or load) the specimen and run the scene's test");
  add_common(run);
  run->add_option("--output,-o", output, "output HDF5 file (default: output.file of the scene)");
  run->add_flag("--quiet,-q", quiet, "no progress line, no warnings");
  std::string series;
  run->add_option("--series", series,
                  "run once per value, packing once, and fit Mohr-Coulomb: --series loading.confining_stress=1e6,3e6,5e6");
  auto* pack = app.add_subcommand("pack", "pack the specimen only and save it (reuse with specimen.load_from)");
  add_common(pack);
  pack->add_option("--output,-o", output, "output HDF5 file (default: output.file of the scene)");
  pack->add_flag("--quiet,-q", quiet, "no progress line");
  auto* check = app.add_subcommand("check", "validate the scene and print every resolved parameter");
  add_common(check);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }

  try {
    const fjdem::Scene scene = fjdem::load_scene(scene_path, overrides);
    if (check->parsed()) {
      print_check(scene);
      return 0;
    }
    // Thread binding the OpenMP runtime asks for; a user's own setting wins.
    setenv("OMP_PROC_BIND", "spread", 0);
    setenv("OMP_PLACES", "threads", 0);
    Kokkos::ScopeGuard kokkos(argc, argv);
    fjdem::RunOptions options;
    options.output = output;
    options.quiet = quiet;
    options.pack_only = pack->parsed();
    if (!series.empty()) {
      const auto eq = series.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == series.size())
        throw fjdem::InputError("--series \"" + series + "\": expected key=value1,value2,...");
      std::vector<std::string> values;
      std::stringstream list(series.substr(eq + 1));
      for (std::string v; std::getline(list, v, ',');) values.push_back(v);
      const auto runs = fjdem::run_series(scene, series.substr(0, eq), values, options);
      for (const auto& r : runs) std::cout << fjdem::format_summary(r) << "\n";
      std::cout << fjdem::format_series(runs) << std::flush;
      return 0;
    }
    const auto summary = fjdem::run_scene(scene, options);
    std::cout << fjdem::format_summary(summary) << std::flush;
    return 0;
  } catch (const fjdem::InputError& e) {
    std::fprintf(stderr, "fjdem: error: %s\n", e.what());
    return 2;
  } catch (const fjdem::RuntimeError& e) {
    std::fprintf(stderr, "fjdem: run stopped: %s\n", e.what());
    return 2;
  }
}
