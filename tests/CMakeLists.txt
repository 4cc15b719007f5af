# Boost.Test suite. Each test program mirrors a folder of src/ and carries a ctest label.
find_package(Boost 1.74 REQUIRED COMPONENTS unit_test_framework)

add_library(banyan_test_support STATIC ${CMAKE_CURRENT_SOURCE_DIR}/support/test_support.cpp)
target_include_directories(banyan_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(banyan_test_support PUBLIC banyan_core Boost::unit_test_framework)
target_compile_definitions(banyan_test_support PUBLIC
  BANYAN_SOURCE_DIR="${CMAKE_SOURCE_DIR}" BANYAN_BINARY_DIR="${CMAKE_BINARY_DIR}"
  BANYAN_EXECUTABLE="$<TARGET_FILE:banyan>")

# banyan_add_test(NAME LABEL source...): one Boost.Test program, registered with ctest.
function(banyan_add_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE banyan_test_support)
  target_compile_definitions(${name} PRIVATE BOOST_TEST_DYN_LINK)
  add_dependencies(${name} banyan)
  add_test(NAME ${name} COMMAND ${name} --log_level=test_suite --report_level=short)
  set_tests_properties(${name} PROPERTIES LABELS "${label}" TIMEOUT 900)
endfunction()

# banyan_add_mpi_test(NAME source...): one Boost.Test program with its own main
# (support/mpi_test.h: MPI initialised, the worst result of all ranks returned), registered as
# NAME_np1, NAME_np2, NAME_np3 under mpirun (label mpi); the timeout makes a hang a failure.
function(banyan_add_mpi_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE banyan_test_support)
  target_compile_definitions(${name} PRIVATE BOOST_TEST_DYN_LINK)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  foreach(np 1 2 3)
    add_test(NAME ${name}_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe ${MPIEXEC_NUMPROC_FLAG} ${np}
                     $<TARGET_FILE:${name}> --log_level=test_suite --report_level=short)
    set_tests_properties(${name}_np${np} PROPERTIES LABELS mpi TIMEOUT 120
                         ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
  endforeach()
endfunction()

file(GLOB BANYAN_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${BANYAN_TEST_DIRS})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
