// Serial and OpenMP run the same membrane-wrapped specimen and must agree to the bit: facet forces
// are gathered per node in a fixed order and the membrane's sums reduced in fixed blocks. Built
// only into a multi-threaded build told where a Serial-backend fjdem lives (FJDEM_SERIAL_REFERENCE).
#include <catch2/catch.hpp>

#include <string>

#include "tests/support.hpp"

#ifdef FJDEM_SERIAL_REFERENCE

using fjdem::testing::read_column;
using fjdem::testing::run_command;

TEST_CASE("Serial and OpenMP give the same membrane coupling and DIC to the bit", "[backends][membrane]") {
  const std::string scene = std::string(FJDEM_SOURCE_DIR) + "/scenes/tests/small_membrane_3d.toml";
  const auto serial_out = fjdem::testing::scratch("membrane_serial.h5").string();
  const auto threaded_out = fjdem::testing::scratch("membrane_threaded.h5").string();
  REQUIRE(run_command(std::string(FJDEM_SERIAL_REFERENCE) + " run " + scene + " --quiet -o " + serial_out).code == 0);
  REQUIRE(run_command(std::string(FJDEM_BINARY) + " run " + scene + " --quiet -o " + threaded_out).code == 0);
  for (const char* column : {"/time_series/deviator_stress", "/time_series/lateral_stress", "/membrane/contact_pressure",
                             "/membrane/cross_section", "/dic/deviation", "/dic_frames/u_horizontal"}) {
    INFO(column);
    const auto a = read_column(serial_out, column);
    REQUIRE(a.size() > 10);
    CHECK(a == read_column(threaded_out, column));
  }
}

#endif
