find_package(benchmark REQUIRED)

add_executable(tandem_bench core_bench.cpp)
target_link_libraries(tandem_bench PRIVATE tandem::core benchmark::benchmark)
