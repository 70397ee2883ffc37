find_package(GTest REQUIRED)
include(GoogleTest)

set(TANDEM_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with numpy, scipy and sklearn (test oracles)")

# tandem_test(NAME LIBRARIES... SOURCES...): a GoogleTest program with the oracle helpers
function(tandem_test name)
  cmake_parse_arguments(ARG "" "" "LIBRARIES;SOURCES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES} oracle.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LIBRARIES} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    TANDEM_PYTHON="${TANDEM_PYTHON}"
    TANDEM_ORACLE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/oracles"
    TANDEM_CLI="$<TARGET_FILE:tandem>")
  add_dependencies(${name} tandem)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

tandem_test(tandem_tests LIBRARIES tandem::control tandem::metrics tandem::steering SOURCES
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
  steering/bid_test.cpp
  steering/fk_steering_test.cpp
  steering/meanshift_test.cpp
  steering/reward_test.cpp
  steering/waiting_frames_test.cpp
  tools/cli_test.cpp
)

if(TANDEM_WITH_HDF5)
  tandem_test(tandem_data_tests LIBRARIES tandem::data SOURCES data/dataset_test.cpp)
endif()

if(TARGET tandem::sim)
  tandem_test(tandem_sim_tests LIBRARIES tandem::sim tandem::metrics SOURCES
    sim/env_test.cpp
    sim/execution_noise_test.cpp
    sim/population_test.cpp
    sim/record_test.cpp
    sim/teleoperator_test.cpp
    sim/video_test.cpp
  )
  # the videos are decoded again with libavformat / libavcodec; OSMesa says which context is
  # current
  target_link_libraries(tandem_sim_tests PRIVATE PkgConfig::LIBAV ${OSMESA_LIBRARY})
endif()

if(TARGET tandem::policy)
  tandem_test(tandem_policy_tests LIBRARIES tandem::policy SOURCES
    policy/distributed_test.cpp
    policy/policy_test.cpp
    policy/samplers_test.cpp
    policy/vision_test.cpp
    policy/synthetic_data.cpp
  )
  target_compile_definitions(tandem_policy_tests PRIVATE TANDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

if(TARGET tandem::runtime)
  tandem_test(tandem_runtime_tests LIBRARIES tandem::runtime SOURCES
    runtime/controller_test.cpp
    wire/msgpack_numpy_test.cpp
  )
  # the codec is checked against an openpi-style packer in Python
  target_compile_definitions(tandem_runtime_tests PRIVATE
    TANDEM_SERVE_CLIENT="${CMAKE_CURRENT_SOURCE_DIR}/serve/openpi_client.py")
endif()

if(TARGET tandem::study)
  tandem_test(tandem_study_tests LIBRARIES tandem::study SOURCES
    study/false_commitment_test.cpp
    study/people_study_test.cpp
    study/report_render_test.cpp
    study/rollout_test.cpp
    study/sim_robot_test.cpp
    study/shards_test.cpp
    study/steering_video_test.cpp
    study/studies_test.cpp
    study/tiny_policy.cpp
    study/transitions_test.cpp
    policy/synthetic_data.cpp
  )
  target_compile_definitions(tandem_study_tests PRIVATE
    TANDEM_RENDER_REPORT="${CMAKE_CURRENT_SOURCE_DIR}/study/render_report.py")
endif()

if(TARGET tandem::serve AND TARGET tandem::study)
  # tandem::study only for the rollout over a server; the server library itself never links sim
  tandem_test(tandem_serve_tests LIBRARIES tandem::serve tandem::study SOURCES
    serve/server_test.cpp
    policy/synthetic_data.cpp
  )
  target_compile_definitions(tandem_serve_tests PRIVATE
    TANDEM_SERVE_CLIENT="${CMAKE_CURRENT_SOURCE_DIR}/serve/openpi_client.py")
endif()
