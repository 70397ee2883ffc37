find_package(benchmark REQUIRED)

add_executable(tandem_bench core_bench.cpp)
target_link_libraries(tandem_bench PRIVATE tandem::control tandem::steering tandem::metrics benchmark::benchmark)

if(TARGET tandem::policy)
  add_executable(tandem_policy_bench policy_bench.cpp)
  target_link_libraries(tandem_policy_bench PRIVATE tandem::policy benchmark::benchmark)
  target_compile_definitions(tandem_policy_bench PRIVATE TANDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

if(TARGET tandem::serve)
  add_executable(tandem_serve_bench serve_bench.cpp)
  target_link_libraries(tandem_serve_bench PRIVATE tandem::serve)
  target_compile_definitions(tandem_serve_bench PRIVATE
    TANDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" TANDEM_PYTHON="/usr/bin/python3")
endif()
