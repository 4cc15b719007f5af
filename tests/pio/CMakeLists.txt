# Parallel I/O under mpirun on 1, 2 and 3 ranks (label mpi): snapshots written collectively with
# the MPI-IO driver against the one-process file (h5diff), and initial conditions read in slabs
# against the whole read. The program initialises MPI itself (custom Boost.Test main) and returns
# the worst result of all ranks; the timeout makes a hang a failure.
add_executable(test_pio test_parallel_io.cpp)
target_link_libraries(test_pio PRIVATE banyan_test_support)
target_compile_definitions(test_pio PRIVATE BOOST_TEST_DYN_LINK)
target_compile_options(test_pio PRIVATE -Wall -Wextra)

foreach(np 1 2 3)
  add_test(NAME test_pio_np${np}
           COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe ${MPIEXEC_NUMPROC_FLAG} ${np}
                   $<TARGET_FILE:test_pio> --log_level=test_suite --report_level=short)
  set_tests_properties(test_pio_np${np} PROPERTIES LABELS mpi TIMEOUT 120
                       ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
endforeach()
