banyan_add_test(test_extremes extremes test_extremes.cpp test_shocks.cpp test_degenerate.cpp test_units.cpp
  test_failures.cpp test_hierarchy.cpp test_collapse.cpp)
