# banyan_core: everything but main(), so tests and benchmarks link the same code the program runs.
# Folders follow the data flow: scene -> ics/particles -> space -> engine -> hydro/gravity ->
# timestep -> io; domain/ splits the space over MPI ranks; app/ holds the command line.
file(GLOB_RECURSE BANYAN_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/base/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/scene/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/particles/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/ics/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/space/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/domain/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/engine/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/hydro/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gravity/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/timestep/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/analytic/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/app/commands/*.cpp)

add_library(banyan_core STATIC ${BANYAN_CORE_SOURCES})
add_dependencies(banyan_core banyan_git_hash)  # build_info.h's commit
# banyan tradeoff draws its figure with the source tree's jobscripts/plot_tradeoff.py.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/app/commands/tradeoff_command.cpp PROPERTIES
  COMPILE_DEFINITIONS BANYAN_JOBSCRIPTS_DIR="${CMAKE_SOURCE_DIR}/jobscripts")
target_include_directories(banyan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_SOURCE_DIR}
  ${CMAKE_BINARY_DIR}/generated)
target_include_directories(banyan_core SYSTEM PUBLIC ${METIS_INCLUDE_DIR} ${FFTW3_INCLUDE_DIR})
target_compile_options(banyan_core PRIVATE -Wall -Wextra)
target_link_libraries(banyan_core PUBLIC yaml-cpp banyan_hdf5 OpenMP::OpenMP_CXX
  MPI::MPI_CXX Threads::Threads ${METIS_LIBRARY} ${FFTW3_LIBRARY} banyan_simd banyan_offload)

add_executable(banyan app/main.cpp)
target_link_libraries(banyan PRIVATE banyan_core)

# The Python module `banyan` (python/): its compiled part `_banyan` next to python/banyan's
# Python files in the build tree (build/python/banyan), importable with PYTHONPATH=build/python.
if(BANYAN_PYTHON)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(banyan_python MODULE python/module.cpp)
  set_target_properties(banyan_python PROPERTIES OUTPUT_NAME _banyan
    LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python/banyan)
  target_link_libraries(banyan_python PRIVATE banyan_core)
  target_compile_definitions(banyan_python PRIVATE BANYAN_EXECUTABLE="$<TARGET_FILE:banyan>")
  add_dependencies(banyan_python banyan)
  file(GLOB BANYAN_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/banyan/*.py)
  foreach(f ${BANYAN_PYTHON_FILES})
    get_filename_component(name ${f} NAME)
    configure_file(${f} ${CMAKE_BINARY_DIR}/python/banyan/${name} COPYONLY)
  endforeach()
endif()
