# Google Benchmark programs (not tests: run them by hand, see each file's header).
if(NOT BANYAN_BUILD_BENCHMARKS)
  return()
endif()
find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(WARNING "Google Benchmark not found (Debian: libbenchmark-dev): benchmarks not built")
  return()
endif()

add_executable(bench_scheduler bench_scheduler.cpp)
target_link_libraries(bench_scheduler PRIVATE banyan_core benchmark::benchmark)
target_compile_options(bench_scheduler PRIVATE -Wall -Wextra)

add_executable(bench_gravity bench_gravity.cpp)
target_link_libraries(bench_gravity PRIVATE banyan_core benchmark::benchmark)
target_compile_options(bench_gravity PRIVATE -Wall -Wextra)

add_executable(bench_simd bench_simd.cpp)
target_link_libraries(bench_simd PRIVATE banyan_core benchmark::benchmark)
target_compile_options(bench_simd PRIVATE -Wall -Wextra -Wno-psabi)

add_executable(bench_periodic bench_periodic.cpp)
target_link_libraries(bench_periodic PRIVATE banyan_core OpenMP::OpenMP_CXX)
target_compile_options(bench_periodic PRIVATE -Wall -Wextra)
