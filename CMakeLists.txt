cmake_minimum_required(VERSION 3.18)
project(fjdem VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(FJDEM_ENABLE_CUDA "Build the kernels for a CUDA-enabled Kokkos (set CMAKE_CXX_COMPILER to its nvcc_wrapper)" OFF)
option(FJDEM_BUILD_TESTS "Build the Catch2 test suite" ON)
option(FJDEM_BUILD_BENCH "Build the benchmark programs" ON)
set(FJDEM_SERIAL_REFERENCE "" CACHE FILEPATH
    "A Serial-backend fjdem; the tests then check that this build gives the same cracks")

find_package(Kokkos REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)

if(FJDEM_ENABLE_CUDA)
  kokkos_check(DEVICES CUDA)
  kokkos_check(OPTIONS CUDA_LAMBDA)
endif()

file(GLOB FJDEM_CORE_SOURCES CONFIGURE_DEPENDS core/*.cpp coupling/*.cpp)
# Sources that include toml++ are host code that must not include Kokkos: they are built without
# Kokkos, so that a CUDA build compiles them with the host compiler (nvcc 13 cannot parse
# toml++ 3.3's table.h). docs/gpu.md
set(FJDEM_HOST_ONLY_SOURCES)
foreach(source ${FJDEM_CORE_SOURCES})
  file(STRINGS ${source} toml_include REGEX "#include <toml\\+\\+/")
  if(toml_include)
    list(APPEND FJDEM_HOST_ONLY_SOURCES ${source})
  endif()
endforeach()
list(REMOVE_ITEM FJDEM_CORE_SOURCES ${FJDEM_HOST_ONLY_SOURCES})
add_library(fjdem_host OBJECT ${FJDEM_HOST_ONLY_SOURCES})
target_include_directories(fjdem_host PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fjdem_host PRIVATE Eigen3::Eigen tomlplusplus::tomlplusplus)
target_compile_definitions(fjdem_host PRIVATE FJDEM_VERSION="${PROJECT_VERSION}")
target_compile_options(fjdem_host PRIVATE -Wall -Wextra)
add_library(fjdem_core STATIC ${FJDEM_CORE_SOURCES} $<TARGET_OBJECTS:fjdem_host>)
target_include_directories(fjdem_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS})
target_link_libraries(fjdem_core PUBLIC Kokkos::kokkos Eigen3::Eigen tomlplusplus::tomlplusplus ${HDF5_C_LIBRARIES})
target_compile_definitions(fjdem_core PUBLIC FJDEM_VERSION="${PROJECT_VERSION}" ${HDF5_DEFINITIONS})
# Eigen is host-only here (coupling/): under nvcc it would mark its functions __host__ __device__
# and warn on every file that includes it.
target_compile_definitions(fjdem_core PUBLIC EIGEN_NO_CUDA)
# `fjdem report` runs this script (core/export.cpp); FJDEM_REPORT_SCRIPT in the environment overrides it.
set_property(SOURCE core/export.cpp APPEND PROPERTY COMPILE_DEFINITIONS
             FJDEM_REPORT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/scripts/report/report.py")
target_compile_options(fjdem_core PRIVATE -Wall -Wextra)

add_executable(fjdem apps/fjdem.cpp)
target_link_libraries(fjdem PRIVATE fjdem_core CLI11::CLI11)

if(FJDEM_BUILD_BENCH)
  add_executable(fjdem_bench_throughput bench/throughput.cpp)
  target_link_libraries(fjdem_bench_throughput PRIVATE fjdem_core)
  add_executable(fjdem_bench_fabric bench/fabric_cost.cpp)
  target_link_libraries(fjdem_bench_fabric PRIVATE fjdem_core)
  add_executable(fjdem_bench_bandwidth bench/bandwidth.cpp)
  target_link_libraries(fjdem_bench_bandwidth PRIVATE fjdem_core)
  add_executable(fjdem_bench_membrane bench/membrane_cost.cpp)
  target_link_libraries(fjdem_bench_membrane PRIVATE fjdem_core)
  add_executable(fjdem_bench_accuracy bench/accuracy.cpp)
  target_link_libraries(fjdem_bench_accuracy PRIVATE fjdem_core)
endif()

if(FJDEM_BUILD_TESTS)
  find_package(Catch2 REQUIRED)
  list(APPEND CMAKE_MODULE_PATH ${Catch2_DIR})
  include(CTest)
  include(Catch)
  file(GLOB_RECURSE FJDEM_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp)
  add_executable(fjdem_tests ${FJDEM_TEST_SOURCES})
  target_link_libraries(fjdem_tests PRIVATE fjdem_core Catch2::Catch2)
  target_compile_definitions(fjdem_tests PRIVATE FJDEM_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
                                                 FJDEM_BINARY="$<TARGET_FILE:fjdem>")
  if(FJDEM_SERIAL_REFERENCE)
    target_compile_definitions(fjdem_tests PRIVATE FJDEM_SERIAL_REFERENCE="${FJDEM_SERIAL_REFERENCE}")
  endif()
  add_dependencies(fjdem_tests fjdem)
  catch_discover_tests(fjdem_tests)
endif()
