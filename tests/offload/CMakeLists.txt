banyan_add_test(test_offload offload test_offload.cpp)
target_link_libraries(test_offload PRIVATE banyan_offload)
# Whole runs through the offload path on the host against the CPU back ends.
banyan_add_test(test_offload_end_to_end offload test_offload_end_to_end.cpp)
target_include_directories(test_offload_end_to_end PRIVATE ${CMAKE_SOURCE_DIR}/tests)
