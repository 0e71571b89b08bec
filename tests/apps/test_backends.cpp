// Serial and OpenMP run the same bonded specimen to failure and must give the same cracks.
// Built only into a multi-threaded build that is told where a Serial-backend fjdem lives
// (FJDEM_SERIAL_REFERENCE, set by scripts/setup.sh).
#include <catch2/catch.hpp>

#include <cstring>
#include <string>
#include <vector>

#include "tests/support.hpp"

#ifdef FJDEM_SERIAL_REFERENCE

using fjdem::testing::read_column;
using fjdem::testing::run_command;

TEST_CASE("Serial and OpenMP give the same crack sequence on a small bonded specimen", "[backends][flat-joint][fabric]") {
  // With fabric on, which only reads the state: its rows are compared too.
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml --set fabric.enabled=true";
  const auto serial_out = fjdem::testing::scratch("serial.h5").string();
  const auto threaded_out = fjdem::testing::scratch("threaded.h5").string();
  REQUIRE(run_command(std::string(FJDEM_SERIAL_REFERENCE) + " run " + scene + " --quiet -o " + serial_out).code == 0);
  REQUIRE(run_command(std::string(FJDEM_BINARY) + " run " + scene + " --quiet -o " + threaded_out).code == 0);

  const auto steps_a = read_column(serial_out, "/cracks/step"), steps_b = read_column(threaded_out, "/cracks/step");
  REQUIRE(steps_a.size() > 100);  // the specimen failed
  REQUIRE(steps_a.size() == steps_b.size());
  // Forces are summed in a fixed order on every backend and wall forces in fixed blocks, so the
  // trajectories are the same to the bit; within a step, cracks are sorted by particle pair and
  // element (the only freedom is the order of atomic slots in the crack buffer).
  for (const char* column : {"step", "type", "first", "second", "element", "x", "y"}) {
    INFO("column " << column);
    CHECK(read_column(serial_out, std::string("/cracks/") + column) ==
          read_column(threaded_out, std::string("/cracks/") + column));
  }
  CHECK(read_column(serial_out, "/time_series/deviator_stress") ==
        read_column(threaded_out, "/time_series/deviator_stress"));
  // Fabric sums run in fixed blocks of contacts (kernels/fabric.hpp): the same to the bit (compared
  // as bits, since undefined entries are NaN).
  for (const char* column : {"fabric/all_count", "fabric/bonded_count", "fabric/all_a", "fabric/bonded_a",
                             "fabric/unbonded_a", "fabric/all_F1", "fabric/all_a_n", "fabric/all_a_t",
                             "fabric_rose/all_count", "fabric_rose/all_mean_fn"}) {
    INFO("column " << column);
    const auto a = read_column(serial_out, std::string("/") + column);
    const auto b = read_column(threaded_out, std::string("/") + column);
    REQUIRE(a.size() == b.size());
    CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
  }
}

TEST_CASE("Serial and OpenMP give the same acoustic-emission catalogue on a small bonded specimen", "[backends][ae]") {
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_bonded_2d.toml --set acoustic_emission.enabled=true";
  const auto serial_out = fjdem::testing::scratch("serial_ae.h5").string();
  const auto threaded_out = fjdem::testing::scratch("threaded_ae.h5").string();
  REQUIRE(run_command(std::string(FJDEM_SERIAL_REFERENCE) + " run " + scene + " --quiet -o " + serial_out).code == 0);
  REQUIRE(run_command(std::string(FJDEM_BINARY) + " run " + scene + " --quiet -o " + threaded_out).code == 0);

  const auto m0_a = read_column(serial_out, "/ae_events/m0"), m0_b = read_column(threaded_out, "/ae_events/m0");
  REQUIRE(m0_a.size() > 20);  // the specimen failed with many events
  REQUIRE(m0_a.size() == m0_b.size());
  // The trajectories are the same to the bit (above), events merge the step's cracks in sorted
  // order and the tensors are summed in a fixed order: M0 agrees to round-off at worst (1e-9).
  for (size_t k = 0; k < m0_a.size(); ++k) {
    INFO("event " << k);
    CHECK(m0_b[k] == Approx(m0_a[k]).epsilon(1e-9));
  }
  for (const char* column : {"id", "first_step", "peak_step", "tension_cracks", "shear_cracks", "source_type", "damage_stage"}) {
    INFO("column " << column);
    CHECK(read_column(serial_out, std::string("/ae_events/") + column) ==
          read_column(threaded_out, std::string("/ae_events/") + column));
  }
}

#endif
