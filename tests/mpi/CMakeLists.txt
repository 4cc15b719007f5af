# Tests of the MPI layer: each program runs under mpirun on 1, 2 and 3 ranks (label mpi,
# banyan_add_mpi_test in tests/CMakeLists.txt).
banyan_add_mpi_test(test_mpi_exchange test_exchange.cpp)
# The space over ranks: the fixed top-level grid, the owners' trees, the foreign neighbours.
banyan_add_mpi_test(test_mpi_space_ownership test_space_ownership.cpp)
