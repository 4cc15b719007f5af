banyan_add_test(test_engine engine test_scheduler.cpp test_statistics.cpp test_outputs.cpp)
# The scheduler tests run graphs on more threads than cores: keep them well under a minute.
set_tests_properties(test_engine PROPERTIES TIMEOUT 120)
