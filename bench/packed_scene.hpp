// Benchmarks that time a scene's test alone pack its specimen once, first, into a file of the
// temporary folder; the runs then read it with specimen.load_from.
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "lab/laboratory.hpp"
#include "io/scene.hpp"

namespace fjdem::bench {

// A file `name` in the temporary folder.
inline std::string temporary_file(const std::string& name) {
  return (std::filesystem::temp_directory_path() / name).string();
}

// Packs the scene (with `overrides`) into temporary_file(name); returns the override that loads it.
inline std::string pack_once(const std::string& scene_path, const std::vector<std::string>& overrides,
                             const std::string& name) {
  RunOptions options;
  options.quiet = true;
  options.pack_only = true;
  options.output = temporary_file(name);
  run_scene(load_scene(scene_path, overrides), options);
  return "specimen.load_from=\"" + options.output + "\"";
}

}  // namespace fjdem::bench
