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
option(FJDEM_NATIVE "Compile for this machine's vector unit (-march=native): faster here, not portable" OFF)
set(FJDEM_SERIAL_REFERENCE "" CACHE FILEPATH
    "A Serial-backend fjdem; the tests then check that this build gives the same cracks")

find_package(Kokkos REQUIRED)
if(FJDEM_NATIVE)
  # Every fjdem kernel is compiled here, so fjdem's flags decide their instruction set (Kokkos's
  # own library holds no kernel of ours).
  add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-march=native>)
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)

if(FJDEM_ENABLE_CUDA)
  kokkos_check(DEVICES CUDA)
  kokkos_check(OPTIONS CUDA_LAMBDA)
endif()

# One library per layer; each links only the layers below it (README, Layout; the include
# arrows are checked by scripts/check_layers.py, a test).
function(fjdem_layer name)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.cpp)
  set(${name}_SOURCES ${sources} PARENT_SCOPE)
endfunction()
foreach(layer core kernels coupling io analysis lab calibrate)
  fjdem_layer(${layer})
endforeach()
# The MPI halo (core/halo_mpi.cpp) joins only a build that asks for MPI (its own library below).
list(REMOVE_ITEM core_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/core/halo_mpi.cpp)
set(FJDEM_WARNINGS -Wall -Wextra)
# Value-safe floating-point flags for the host kernels: no errno from sqrt (a branch around every
# square root) and no trapping (conditionals of arithmetic may become selects). Neither changes a
# result: no reassociation, no contraction.
if(NOT FJDEM_ENABLE_CUDA AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(FJDEM_KERNEL_FLAGS -fno-math-errno -fno-trapping-math)
endif()

# core + kernels: data, the time loop and the device code (Kokkos).
add_library(fjdem_core STATIC ${core_SOURCES} ${kernels_SOURCES})
target_include_directories(fjdem_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fjdem_core PUBLIC Kokkos::kokkos)
target_compile_options(fjdem_core PRIVATE ${FJDEM_WARNINGS} ${FJDEM_KERNEL_FLAGS})

# coupling: the FEM membrane (Eigen, host), its exchange with the particles, the virtual DIC.
add_library(fjdem_coupling STATIC ${coupling_SOURCES})
target_link_libraries(fjdem_coupling PUBLIC fjdem_core Eigen3::Eigen)
# Eigen is host-only here: under nvcc it would mark its functions __host__ __device__ and warn on
# every file that includes it.
target_compile_definitions(fjdem_coupling PUBLIC EIGEN_NO_CUDA)
target_compile_options(fjdem_coupling PRIVATE ${FJDEM_WARNINGS})

# Host code in a layer that also uses Kokkos: built without Kokkos, as an object library whose
# objects join the layer's library. Kokkos's launcher hands every source of a target that links
# Kokkos to nvcc_wrapper, and nvcc costs several times what g++ does per file, so a CUDA build
# compiles these with the host compiler; a listed file that reached a Kokkos header would fail to
# compile. The toml++ sources must be here (nvcc 13 cannot parse toml++ 3.3's table.h). docs/gpu.md
function(fjdem_host_only target)
  add_library(${target} OBJECT ${ARGN})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS})
  target_link_libraries(${target} PRIVATE Eigen3::Eigen tomlplusplus::tomlplusplus)
  target_compile_definitions(${target} PRIVATE FJDEM_VERSION="${PROJECT_VERSION}" EIGEN_NO_CUDA ${HDF5_DEFINITIONS})
  target_compile_options(${target} PRIVATE ${FJDEM_WARNINGS})
endfunction()
# The sources of `layer` named (without folder) in ARGN move from ${layer}_SOURCES into
# fjdem_${layer}_host.
macro(fjdem_host_sources layer)
  set(fjdem_listed)
  foreach(name ${ARGN})
    list(APPEND fjdem_listed ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/${name})
  endforeach()
  list(REMOVE_ITEM ${layer}_SOURCES ${fjdem_listed})
  fjdem_host_only(fjdem_${layer}_host ${fjdem_listed})
endmacro()

# io: HDF5 output, XDMF, checkpoints, the scene parser; only the checkpoint files see Kokkos
# (core/state_archive.hpp saves Views).
fjdem_host_sources(io export.cpp hdf5.cpp output.cpp output_datasets.cpp output_frames.cpp output_specimen.cpp
                   output_tables.cpp run_tables.cpp scene.cpp text.cpp xdmf.cpp)
add_library(fjdem_io STATIC ${io_SOURCES} $<TARGET_OBJECTS:fjdem_io_host>)
target_include_directories(fjdem_io PUBLIC ${HDF5_INCLUDE_DIRS})
target_link_libraries(fjdem_io PUBLIC fjdem_core tomlplusplus::tomlplusplus ${HDF5_C_LIBRARIES})
target_compile_definitions(fjdem_io PUBLIC FJDEM_VERSION="${PROJECT_VERSION}" ${HDF5_DEFINITIONS})
target_compile_options(fjdem_io PRIVATE ${FJDEM_WARNINGS})
# `fjdem report` runs this script (io/export.cpp); FJDEM_REPORT_SCRIPT in the environment overrides it.
# A generated header, not a -D: in a CUDA build Kokkos's launcher loses the quotes of a string
# definition on its way to the host compiler.
file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/fjdem_report_script.hpp
     CONTENT "#define FJDEM_REPORT_SCRIPT \"${CMAKE_CURRENT_SOURCE_DIR}/scripts/report/report.py\"\n")
target_include_directories(fjdem_io_host PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)

# analysis: host post-processing. No Kokkos: the library does not see its headers.
add_library(fjdem_analysis STATIC ${analysis_SOURCES})
target_include_directories(fjdem_analysis PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS})
target_link_libraries(fjdem_analysis PUBLIC Eigen3::Eigen ${HDF5_C_LIBRARIES})
target_compile_definitions(fjdem_analysis PUBLIC ${HDF5_DEFINITIONS} EIGEN_NO_CUDA)
target_compile_options(fjdem_analysis PRIVATE ${FJDEM_WARNINGS})

# lab: specimen, packing, the laboratory stages, run/series/restart, summary.
fjdem_host_sources(lab ae_report.cpp progress.cpp summary.cpp)
add_library(fjdem_lab STATIC ${lab_SOURCES} $<TARGET_OBJECTS:fjdem_lab_host>)
target_link_libraries(fjdem_lab PUBLIC fjdem_analysis fjdem_io fjdem_coupling fjdem_core)
target_compile_options(fjdem_lab PRIVATE ${FJDEM_WARNINGS})

# calibrate: targets, solver, jobs (host only: it includes toml++); links the lab for the child runs.
fjdem_host_only(fjdem_calibrate_objects ${calibrate_SOURCES})
add_library(fjdem_calibrate STATIC $<TARGET_OBJECTS:fjdem_calibrate_objects>)
target_link_libraries(fjdem_calibrate PUBLIC fjdem_lab)

# MPI: the distributed time loop (docs/scaling.md, issue 21). Off by default: without it nothing
# of MPI is built or linked and a run is exactly the single process.
option(FJDEM_ENABLE_MPI "build the MPI halo and its checks (mpirun -np N)" OFF)
if(FJDEM_ENABLE_MPI)
  find_package(MPI REQUIRED COMPONENTS CXX)
  add_library(fjdem_mpi STATIC core/halo_mpi.cpp)
  target_link_libraries(fjdem_mpi PUBLIC fjdem_core MPI::MPI_CXX)
  target_compile_options(fjdem_mpi PRIVATE ${FJDEM_WARNINGS})
endif()

add_executable(fjdem apps/fjdem.cpp)
target_link_libraries(fjdem PRIVATE fjdem_calibrate fjdem_lab CLI11::CLI11)
if(FJDEM_ENABLE_MPI)  # fjdem run under mpirun; outside mpirun it runs as without MPI
  target_link_libraries(fjdem PRIVATE fjdem_mpi)
  target_compile_definitions(fjdem PRIVATE FJDEM_WITH_MPI)
endif()

if(FJDEM_BUILD_BENCH)
  add_executable(fjdem_bench_throughput bench/throughput.cpp)
  target_link_libraries(fjdem_bench_throughput PRIVATE fjdem_lab)
  add_executable(fjdem_bench_fabric bench/fabric_cost.cpp)
  target_link_libraries(fjdem_bench_fabric PRIVATE fjdem_lab)
  add_executable(fjdem_bench_bandwidth bench/bandwidth.cpp)
  target_link_libraries(fjdem_bench_bandwidth PRIVATE fjdem_lab)
  add_executable(fjdem_bench_membrane bench/membrane_cost.cpp)
  target_link_libraries(fjdem_bench_membrane PRIVATE fjdem_lab)
  add_executable(fjdem_bench_accuracy bench/accuracy.cpp)
  target_link_libraries(fjdem_bench_accuracy PRIVATE fjdem_lab)
endif()

if(FJDEM_BUILD_TESTS)
  find_package(Catch2 REQUIRED)
  list(APPEND CMAKE_MODULE_PATH ${Catch2_DIR})
  include(CTest)
  include(Catch)
  file(GLOB_RECURSE FJDEM_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp)
  list(FILTER FJDEM_TEST_SOURCES EXCLUDE REGEX "/tests/mpi/")  # programs of their own, run under mpirun
  add_executable(fjdem_tests ${FJDEM_TEST_SOURCES})
  target_link_libraries(fjdem_tests PRIVATE fjdem_calibrate fjdem_lab Catch2::Catch2)
  target_compile_definitions(fjdem_tests PRIVATE FJDEM_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
                                                 FJDEM_BINARY="$<TARGET_FILE:fjdem>")
  if(FJDEM_SERIAL_REFERENCE)
    target_compile_definitions(fjdem_tests PRIVATE FJDEM_SERIAL_REFERENCE="${FJDEM_SERIAL_REFERENCE}")
  endif()
  add_dependencies(fjdem_tests fjdem)
  # Kills fjdem at a chosen write or rename (tests/apps/test_kill.cpp), through LD_PRELOAD.
  add_library(fjdem_kill_shim SHARED tests/support/kill_shim.c)
  target_link_libraries(fjdem_kill_shim PRIVATE ${CMAKE_DL_LIBS})
  target_compile_definitions(fjdem_tests PRIVATE FJDEM_KILL_SHIM="$<TARGET_FILE:fjdem_kill_shim>")
  add_dependencies(fjdem_tests fjdem_kill_shim)
  # The execution spaces of this Kokkos build, for the tests templated over them (tests/spaces.hpp).
  set(test_spaces)
  foreach(device ${Kokkos_DEVICES})
    if(device STREQUAL "SERIAL")
      list(APPEND test_spaces "Kokkos::Serial")
    elseif(device STREQUAL "OPENMP")
      list(APPEND test_spaces "Kokkos::OpenMP")
    elseif(device STREQUAL "THREADS")
      list(APPEND test_spaces "Kokkos::Threads")
    elseif(device STREQUAL "CUDA")
      list(APPEND test_spaces "Kokkos::Cuda")
    else()
      message(WARNING "fjdem: the tests do not run on the Kokkos device ${device} (not in tests/spaces.hpp's list)")
    endif()
  endforeach()
  if(NOT test_spaces)
    message(FATAL_ERROR "fjdem: Kokkos_DEVICES (${Kokkos_DEVICES}) names no execution space the tests know")
  endif()
  string(REPLACE ";" ", " test_spaces "${test_spaces}")
  file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/fjdem_test_spaces.hpp
       CONTENT "// Written by CMake from Kokkos_DEVICES = ${Kokkos_DEVICES}.\n#pragma once\n#include <tuple>\n#include <Kokkos_Core.hpp>\nnamespace fjdem::testing {\nusing EnabledSpaces = std::tuple<${test_spaces}>;\n}\n")
  target_include_directories(fjdem_tests PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
  catch_discover_tests(fjdem_tests)

  # The distributed time loop against the single process, on 1, 2 and 4 ranks (oversubscribed on a
  # 2-core machine: each rank one thread). tests/mpi/mpi_step_check.cpp says what is compared.
  if(FJDEM_ENABLE_MPI)
    add_executable(fjdem_mpi_check tests/mpi/mpi_step_check.cpp)
    target_link_libraries(fjdem_mpi_check PRIVATE fjdem_mpi fjdem_lab)
    function(fjdem_mpi_case name scene steps)  # ARGN: --set overrides
      foreach(ranks 1 2 4)
        add_test(NAME mpi_${name}_np${ranks}_equals_one_process
                 COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} --oversubscribe ${MPIEXEC_PREFLAGS}
                         $<TARGET_FILE:fjdem_mpi_check> ${scene} ${steps} ${ARGN} ${MPIEXEC_POSTFLAGS})
        set_tests_properties(mpi_${name}_np${ranks}_equals_one_process PROPERTIES PROCESSORS ${ranks}
                             ENVIRONMENT "OMP_NUM_THREADS=1;OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
      endforeach()
    endfunction()
    # Big enough that a rank's ghosts are a small part of the other ranks' particles, long enough
    # for hundreds of cracks and several neighbour rebuilds (each one chooses the ghosts again).
    fjdem_mpi_case(bonded_2d ${CMAKE_CURRENT_SOURCE_DIR}/scenes/tests/small_bonded_2d.toml 12000
                   --set specimen.width=0.02 --set specimen.height=0.04)
    # Platens four times faster: the specimen breaks up, 122 rebuilds, and ghosts arrive.
    fjdem_mpi_case(fast_2d ${CMAKE_CURRENT_SOURCE_DIR}/scenes/tests/small_bonded_2d.toml 7000
                   --set loading.platen_speed=0.2)
    fjdem_mpi_case(bonded_3d ${CMAKE_CURRENT_SOURCE_DIR}/scenes/ucs_3d_redbed.toml 4000
                   --set specimen.width=0.02 --set specimen.height=0.04 --set specimen.mean_radius=1.5e-3
                   --set flat_joint.tensile_strength=3e6 --set flat_joint.cohesion=4.5e6)
    # kill -9 of one rank after the checkpoint, restart from every rank's checkpoint, compare whole.
    add_test(NAME mpi_kill_one_rank_and_restart_equals_one_process
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi/kill_restart.sh ${MPIEXEC_EXECUTABLE}
                     $<TARGET_FILE:fjdem_mpi_check> ${CMAKE_CURRENT_SOURCE_DIR}/scenes/tests/small_bonded_2d.toml 7000 3000
                     --set loading.platen_speed=0.2)
    set_tests_properties(mpi_kill_one_rank_and_restart_equals_one_process PROPERTIES PROCESSORS 2
                         ENVIRONMENT "OMP_NUM_THREADS=1;OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
    # fjdem run under mpirun: the whole test's output file against the single process's.
    foreach(ranks 1 2 4)
      add_test(NAME mpi_run_2d_np${ranks}_output_equals_one_process
               COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi/run_equals_one_process.sh $<TARGET_FILE:fjdem> ${ranks}
                       ${CMAKE_CURRENT_SOURCE_DIR}/scenes/tests/small_bonded_2d.toml)
      add_test(NAME mpi_run_3d_np${ranks}_output_equals_one_process
               COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi/run_equals_one_process.sh $<TARGET_FILE:fjdem> ${ranks}
                       ${CMAKE_CURRENT_SOURCE_DIR}/scenes/ucs_3d_redbed.toml --set specimen.width=0.02
                       --set specimen.height=0.04 --set specimen.mean_radius=1.5e-3 --set flat_joint.tensile_strength=3e6
                       --set flat_joint.cohesion=4.5e6 --set acoustic_emission.enabled=false --set fabric.enabled=false)
    endforeach()
    add_test(NAME mpi_run_kill_one_rank_while_it_checkpoints_and_restart_equals_one_process
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi/run_kill_restart.sh $<TARGET_FILE:fjdem>
                     $<TARGET_FILE:fjdem_kill_shim> ${CMAKE_CURRENT_SOURCE_DIR}/scenes/tests/small_bonded_2d.toml)
    add_test(NAME mpi_run_refuses_what_it_cannot_do_yet_and_stops_every_rank_on_a_fault
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi/run_refusals.sh $<TARGET_FILE:fjdem>
                     ${CMAKE_CURRENT_SOURCE_DIR}/scenes)
    # Ranks spin while they wait: two 4-rank tests side by side on 2 cores run 8 times slower.
    foreach(ranks 1 2 4)
      set_tests_properties(mpi_run_2d_np${ranks}_output_equals_one_process mpi_run_3d_np${ranks}_output_equals_one_process
                           PROPERTIES PROCESSORS ${ranks})
    endforeach()
    set_tests_properties(mpi_run_kill_one_rank_while_it_checkpoints_and_restart_equals_one_process
                         mpi_run_refuses_what_it_cannot_do_yet_and_stops_every_rank_on_a_fault PROPERTIES PROCESSORS 2)
  endif()

  # The layers (README, Layout): every include points down, and a wrong-way one is caught.
  find_program(FJDEM_PYTHON python3 REQUIRED)
  add_test(NAME layers_every_include_points_down
           COMMAND ${FJDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME layers_an_upward_include_is_reported
           COMMAND ${FJDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py --self-test)

  # Each public header compiles on its own (twice in one file: its include guard works), with
  # only what its layer's library sees: an analysis/ header that reached Kokkos would fail here.
  option(FJDEM_CHECK_HEADERS "Test that every header compiles on its own" ON)
  if(FJDEM_CHECK_HEADERS)
    set(header_check_targets)
    foreach(layer core kernels coupling io analysis lab calibrate)
      file(GLOB headers RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS ${layer}/*.hpp)
      if(NOT FJDEM_ENABLE_MPI)
        list(REMOVE_ITEM headers core/halo_mpi.hpp)  # needs mpi.h
      endif()
      set(units)
      foreach(header ${headers})
        string(REPLACE "/" "__" unit ${header})
        set(unit ${CMAKE_CURRENT_BINARY_DIR}/header_check/${unit}.cpp)
        file(CONFIGURE OUTPUT ${unit} CONTENT "#include \"${header}\"\n#include \"${header}\"\n")
        list(APPEND units ${unit})
      endforeach()
      set(library fjdem_${layer})
      if(layer STREQUAL "kernels")
        set(library fjdem_core)
      elseif(layer STREQUAL "calibrate")
        set(library fjdem_calibrate_objects)
      endif()
      add_library(fjdem_header_check_${layer} OBJECT EXCLUDE_FROM_ALL ${units})
      if(layer STREQUAL "calibrate")
        target_include_directories(fjdem_header_check_${layer} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
      else()
        target_link_libraries(fjdem_header_check_${layer} PRIVATE ${library})
      endif()
      if(layer STREQUAL "core" AND FJDEM_ENABLE_MPI)
        target_link_libraries(fjdem_header_check_${layer} PRIVATE MPI::MPI_CXX)
      endif()
      list(APPEND header_check_targets fjdem_header_check_${layer})
    endforeach()
    add_custom_target(fjdem_header_check DEPENDS ${header_check_targets})
    add_test(NAME layers_every_header_compiles_alone
             COMMAND ${CMAKE_COMMAND} --build ${CMAKE_CURRENT_BINARY_DIR} --target fjdem_header_check)
  endif()
endif()
