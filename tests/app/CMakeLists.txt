banyan_add_test(test_cli app test_cli.cpp test_modules.cpp)
banyan_add_test(test_tradeoff app test_tradeoff.cpp)
# The program under mpirun (FindMPI's MPIEXEC_EXECUTABLE).
banyan_add_test(test_mpi mpi test_mpi.cpp)
target_compile_definitions(test_mpi PRIVATE BANYAN_MPIEXEC="${MPIEXEC_EXECUTABLE}")
