# fjdem's build dependencies carried to a machine without them (bench/gpu/prepare.sh copies this
# file to build/gpu-carry/deps/, next to include/ and lib/). bench/gpu/run.sh passes it as
# CMAKE_PROJECT_INCLUDE_BEFORE: it defines the packages fjdem's CMakeLists.txt asks for as imported
# targets on the carried files, and links with an RPATH (transitive: --disable-new-dtags) to the
# carried libraries, so that nothing needs LD_LIBRARY_PATH.
get_filename_component(_fjdem_deps "${CMAKE_CURRENT_LIST_DIR}" ABSOLUTE)
set(_inc "${_fjdem_deps}/include")
set(_lib "${_fjdem_deps}/lib")

function(_fjdem_package name version body)
  set(dir "${CMAKE_BINARY_DIR}/fjdem-deps/${name}")
  file(WRITE "${dir}/${name}Config.cmake" "${body}\nset(${name}_FOUND TRUE)\n")
  file(WRITE "${dir}/${name}ConfigVersion.cmake"
       "set(PACKAGE_VERSION ${version})\nset(PACKAGE_VERSION_COMPATIBLE TRUE)\n")
  set(${name}_DIR "${dir}" CACHE PATH "carried ${name}" FORCE)
endfunction()

_fjdem_package(Eigen3 3.4.0 "if(NOT TARGET Eigen3::Eigen)
  add_library(Eigen3::Eigen INTERFACE IMPORTED)
  set_target_properties(Eigen3::Eigen PROPERTIES INTERFACE_INCLUDE_DIRECTORIES \"${_inc}/eigen3\")
endif()")
_fjdem_package(CLI11 2.1.2 "if(NOT TARGET CLI11::CLI11)
  add_library(CLI11::CLI11 INTERFACE IMPORTED)
  set_target_properties(CLI11::CLI11 PROPERTIES INTERFACE_INCLUDE_DIRECTORIES \"${_inc}\")
endif()")
# Debian builds toml++ as a shared library.
_fjdem_package(tomlplusplus 3.3.0 "if(NOT TARGET tomlplusplus::tomlplusplus)
  add_library(tomlplusplus::tomlplusplus SHARED IMPORTED)
  set_target_properties(tomlplusplus::tomlplusplus PROPERTIES IMPORTED_LOCATION \"${_lib}/libtomlplusplus.so.3\"
    INTERFACE_INCLUDE_DIRECTORIES \"${_inc}\" INTERFACE_COMPILE_DEFINITIONS \"TOML_HEADER_ONLY=0;TOML_SHARED_LIB=1\")
endif()")
_fjdem_package(Catch2 2.13.10 "if(NOT TARGET Catch2::Catch2)
  add_library(Catch2::Catch2 INTERFACE IMPORTED)
  set_target_properties(Catch2::Catch2 PROPERTIES INTERFACE_INCLUDE_DIRECTORIES \"${_inc}\")
endif()")
# Catch.cmake (catch_discover_tests) from the carried copy.
file(COPY "${_fjdem_deps}/cmake/Catch.cmake" "${_fjdem_deps}/cmake/CatchAddTests.cmake"
     DESTINATION "${CMAKE_BINARY_DIR}/fjdem-deps/Catch2")

# HDF5 through a find module of our own, found before CMake's.
file(WRITE "${CMAKE_BINARY_DIR}/fjdem-deps/modules/FindHDF5.cmake" "
set(HDF5_FOUND TRUE)
set(HDF5_C_FOUND TRUE)
set(HDF5_VERSION 1.10.8)
set(HDF5_INCLUDE_DIRS \"${_inc}/hdf5/serial\")
set(HDF5_C_LIBRARIES \"${_lib}/libhdf5_serial.so\")
set(HDF5_LIBRARIES \${HDF5_C_LIBRARIES})
set(HDF5_DEFINITIONS \"\")
")
list(PREPEND CMAKE_MODULE_PATH "${CMAKE_BINARY_DIR}/fjdem-deps/modules")

set(CMAKE_BUILD_RPATH "${_lib}" CACHE STRING "carried libraries" FORCE)
set(CMAKE_EXE_LINKER_FLAGS "${CMAKE_EXE_LINKER_FLAGS} -Wl,--disable-new-dtags" CACHE STRING "" FORCE)
