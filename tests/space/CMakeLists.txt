banyan_add_test(test_space space test_neighbours.cpp test_ownership.cpp)
