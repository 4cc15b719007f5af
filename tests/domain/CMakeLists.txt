banyan_add_test(test_domain domain test_partition.cpp test_partition_cli.cpp)
