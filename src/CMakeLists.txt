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
# banyan tradeoff draws its figure with the source tree's jobscripts/plot_tradeoff.py.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/app/commands/tradeoff.cpp PROPERTIES
  COMPILE_DEFINITIONS BANYAN_JOBSCRIPTS_DIR="${CMAKE_SOURCE_DIR}/jobscripts")
target_include_directories(banyan_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_SOURCE_DIR}
  ${CMAKE_BINARY_DIR}/generated)
target_include_directories(banyan_core SYSTEM PUBLIC ${METIS_INCLUDE_DIR})
target_compile_options(banyan_core PRIVATE -Wall -Wextra)
target_link_libraries(banyan_core PUBLIC yaml-cpp banyan_hdf5 OpenMP::OpenMP_CXX
  MPI::MPI_CXX Threads::Threads ${METIS_LIBRARY} banyan_simd)

add_executable(banyan app/main.cpp)
target_link_libraries(banyan PRIVATE banyan_core)
