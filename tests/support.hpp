// Helpers shared by tests: reading result columns back from an output file, running fjdem.
#pragma once
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/particles.hpp"

namespace fjdem::testing {

// Particles of one radius and density 2500 kg/m^3 at the given centres and velocities (only the
// first Dim components of each are used).
template <int Dim>
Particles<Dim> make_particles(const std::vector<std::array<double, 3>>& x, const std::vector<std::array<double, 3>>& v,
                              double radius) {
  const int n = static_cast<int>(x.size());
  Particles<Dim> p(n);
  auto hx = Kokkos::create_mirror_view(p.x);
  auto hv = Kokkos::create_mirror_view(p.v);
  auto hr = Kokkos::create_mirror_view(p.radius);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < Dim; ++k) {
      hx(i, k) = x[i][k];
      hv(i, k) = v[i][k];
    }
    hr(i) = radius;
  }
  Kokkos::deep_copy(p.x, hx);
  Kokkos::deep_copy(p.v, hv);
  Kokkos::deep_copy(p.radius, hr);
  assign_mass(p, 2500.0);
  return p;
}

// Every value of a dataset as doubles, row-major, e.g. "/time_series/axial_strain" or the
// (rows, 3) "/dic_frames/u".
inline std::vector<double> read_column(const std::string& path, const std::string& dataset) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) throw std::runtime_error("cannot open " + path);
  const hid_t set = H5Dopen2(file, dataset.c_str(), H5P_DEFAULT);
  if (set < 0) {
    H5Fclose(file);
    throw std::runtime_error("no dataset " + dataset + " in " + path);
  }
  const hid_t space = H5Dget_space(set);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  std::vector<double> values(n > 0 ? static_cast<std::size_t>(n) : 0);
  if (n > 0) H5Dread(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  H5Sclose(space);
  H5Dclose(set);
  H5Fclose(file);
  return values;
}

// A file in a per-process scratch folder.
inline std::filesystem::path scratch(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("fjdem_test_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  return dir / name;
}

struct CommandResult {
  int code;
  std::string output;  // stdout and stderr
};

inline CommandResult run_command(const std::string& command) {
  static int counter = 0;
  const auto log = scratch("command_" + std::to_string(counter++) + ".log");
  const int status = std::system((command + " > " + log.string() + " 2>&1").c_str());
  std::ifstream in(log);
  std::stringstream text;
  text << in.rdbuf();
  std::filesystem::remove(log);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text.str()};
}

}  // namespace fjdem::testing
