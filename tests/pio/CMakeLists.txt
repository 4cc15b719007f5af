# Parallel I/O under mpirun on 1, 2 and 3 ranks (label mpi): snapshots written collectively with
# the MPI-IO driver against the one-process file (h5diff), and initial conditions read in slabs
# against the whole read.
banyan_add_mpi_test(test_pio test_parallel_io.cpp)
