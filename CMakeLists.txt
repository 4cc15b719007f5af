cmake_minimum_required(VERSION 3.25)
project(Banyan VERSION 0.1.0 LANGUAGES C CXX)

# Banyan: smoothed particle hydrodynamics with self-gravity.
# Every dependency comes from Debian packages (see jobscripts/setup.sh); nothing is downloaded.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# No -march flags: Highway dispatches to the best SIMD target at run time.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

option(BANYAN_BUILD_TESTS "Build the Boost.Test suite" ON)
option(BANYAN_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(BANYAN_PYTHON "Build the Python module (pybind11-dev, python3-dev)" ON)
# off | nvptx: the OpenMP target loops (offload/) for the host only, or for NVIDIA GPUs too.
set(BANYAN_OFFLOAD "off" CACHE STRING "OpenMP target offload of offload/: off or nvptx")
# The Python module links the same libraries as the program: position-independent code.
if(BANYAN_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

find_package(OpenMP REQUIRED)
find_package(MPI REQUIRED COMPONENTS C CXX)
find_package(yaml-cpp REQUIRED)
find_package(hwy REQUIRED)
find_package(Threads REQUIRED)

# Debian's parallel HDF5 (libhdf5-openmpi-dev) lives under hdf5/openmpi.
find_path(HDF5_INCLUDE_DIR hdf5.h
  HINTS /usr/include/hdf5/openmpi /usr/include/hdf5/serial REQUIRED)
find_library(HDF5_C_LIBRARY NAMES hdf5_openmpi hdf5
  HINTS /usr/lib/x86_64-linux-gnu/hdf5/openmpi /usr/lib/aarch64-linux-gnu/hdf5/openmpi REQUIRED)
add_library(banyan_hdf5 INTERFACE)
target_include_directories(banyan_hdf5 SYSTEM INTERFACE ${HDF5_INCLUDE_DIR})
target_link_libraries(banyan_hdf5 INTERFACE ${HDF5_C_LIBRARY} MPI::MPI_C)

find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
# FFTW3 (double): the particle mesh of periodic self-gravity.
find_path(FFTW3_INCLUDE_DIR fftw3.h REQUIRED)
find_library(FFTW3_LIBRARY fftw3 REQUIRED)

# Provenance written into --version and every snapshot: the compiler and flags at configure
# time, the commit at every build (banyan_git_hash; the targets that include build_info.h
# depend on it).
configure_file(src/app/build_info.h.in ${CMAKE_BINARY_DIR}/generated/build_info.h @ONLY)
add_custom_target(banyan_git_hash
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUTPUT=${CMAKE_BINARY_DIR}/generated/git_hash.h
          -P ${CMAKE_SOURCE_DIR}/src/app/git_hash.cmake
  BYPRODUCTS ${CMAKE_BINARY_DIR}/generated/git_hash.h
  COMMENT "Commit of this build")

add_subdirectory(src)
add_subdirectory(simd)
add_subdirectory(offload)

if(BANYAN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
