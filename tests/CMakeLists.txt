find_package(GTest REQUIRED)
include(GoogleTest)

set(TANDEM_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with numpy, scipy and sklearn (test oracles)")

add_executable(tandem_tests
  core/action_test.cpp
  core/csv_test.cpp
  core/statistics_test.cpp
  control/aligner_test.cpp
  control/executor_test.cpp
  control/safety_filter_test.cpp
  metrics/jerk_test.cpp
  metrics/kde_test.cpp
  metrics/path_test.cpp
  steering/basins_test.cpp
  steering/fk_steering_test.cpp
  steering/meanshift_test.cpp
  steering/reward_test.cpp
  steering/waiting_frames_test.cpp
  tools/cli_test.cpp
  oracle.cpp
)
target_include_directories(tandem_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tandem_tests PRIVATE tandem::core GTest::gtest_main)
target_compile_definitions(tandem_tests PRIVATE
  TANDEM_PYTHON="${TANDEM_PYTHON}"
  TANDEM_ORACLE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/oracles"
  TANDEM_CLI="$<TARGET_FILE:tandem>")
add_dependencies(tandem_tests tandem)
gtest_discover_tests(tandem_tests DISCOVERY_TIMEOUT 60)
