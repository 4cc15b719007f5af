# Tests of the MPI layer: each program runs under mpirun on 1, 2 and 3 ranks (label mpi). The
# programs initialise MPI themselves (custom Boost.Test main) and return the worst result of all
# ranks, so a failure on any rank fails the test; the timeout makes a hang a failure.
add_executable(test_mpi_exchange test_exchange.cpp)
target_link_libraries(test_mpi_exchange PRIVATE banyan_core Boost::unit_test_framework)
target_compile_definitions(test_mpi_exchange PRIVATE BOOST_TEST_DYN_LINK)
target_compile_options(test_mpi_exchange PRIVATE -Wall -Wextra)

foreach(np 1 2 3)
  add_test(NAME test_mpi_exchange_np${np}
           COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe ${MPIEXEC_NUMPROC_FLAG} ${np}
                   $<TARGET_FILE:test_mpi_exchange> --log_level=test_suite --report_level=short)
  set_tests_properties(test_mpi_exchange_np${np} PROPERTIES LABELS mpi TIMEOUT 120
                       ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
endforeach()

# The space over ranks: the fixed top-level grid, the owners' trees, the foreign neighbours.
add_executable(test_mpi_space_ownership test_space_ownership.cpp)
target_link_libraries(test_mpi_space_ownership PRIVATE banyan_core Boost::unit_test_framework)
target_compile_definitions(test_mpi_space_ownership PRIVATE BOOST_TEST_DYN_LINK)
target_compile_options(test_mpi_space_ownership PRIVATE -Wall -Wextra)

foreach(np 1 2 3)
  add_test(NAME test_mpi_space_ownership_np${np}
           COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe ${MPIEXEC_NUMPROC_FLAG} ${np}
                   $<TARGET_FILE:test_mpi_space_ownership> --log_level=test_suite --report_level=short)
  set_tests_properties(test_mpi_space_ownership_np${np} PROPERTIES LABELS mpi TIMEOUT 120
                       ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
endforeach()
