cmake_minimum_required(VERSION 3.25)
project(tandem VERSION 0.1.0 LANGUAGES C CXX)  # C: FindHDF5 probes with a C compiler

# Components. The core library (core, control, steering, metrics) needs only header libraries and
# fmt, so that a GPU machine with LibTorch alone can build the policy part later; each heavy
# component (policy, simulator, HDF5 data, server) gets its own TANDEM_WITH_* option when it lands.
option(TANDEM_BUILD_TOOLS "Build the tandem command-line tool" ON)
option(TANDEM_BUILD_TESTS "Build the unit and oracle tests" ON)
option(TANDEM_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(TANDEM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TANDEM_WITH_SIM "Build the MuJoCo simulator (libmujoco-dev, libosmesa6-dev, libpng-dev)" ON)
option(TANDEM_WITH_HDF5 "Build HDF5 dataset reading and writing (libhdf5-dev)" ON)
option(TANDEM_WITH_TORCH "Build the LibTorch policies (libtorch-dev; CPU or CUDA builds)" ON)
option(TANDEM_WITH_SERVER "Build the openpi-protocol server and client (libmsgpack-cxx-dev, libboost-dev)" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

add_compile_options(-Wall -Wextra -Wpedantic)
if(TANDEM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(fmt REQUIRED)

add_library(tandem_core
  src/core/action.cpp
  src/core/atomic_file.cpp
  src/data/episode.cpp
  src/data/leakage.cpp
  src/data/normalizer.cpp
  src/core/csv.cpp
  src/core/min_jerk.cpp
  src/core/random.cpp
  src/core/robot_state.cpp
  src/core/statistics.cpp
  src/control/aligner.cpp
  src/control/executor.cpp
  src/control/safety_filter.cpp
  src/metrics/jerk.cpp
  src/metrics/kde.cpp
  src/metrics/path.cpp
  src/policy/chunk_codec.cpp
  src/policy/ddim_sampler.cpp
  src/policy/flow_sampler.cpp
  src/policy/noise_schedule.cpp
  src/steering/basin_pull.cpp
  src/steering/basins.cpp
  src/steering/fk_steering.cpp
  src/steering/meanshift.cpp
  src/steering/mixture_flow_sampler.cpp
  src/steering/reward.cpp
  src/steering/sampler.cpp
  src/steering/waiting_frames.cpp
)
add_library(tandem::core ALIAS tandem_core)
target_include_directories(tandem_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(tandem_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
target_compile_definitions(tandem_core PUBLIC TANDEM_VERSION="${PROJECT_VERSION}")

if(TANDEM_WITH_HDF5)
  find_package(HDF5 REQUIRED COMPONENTS C)
  add_library(tandem_data src/data/dataset.cpp src/data/windows.cpp)
  add_library(tandem::data ALIAS tandem_data)
  target_link_libraries(tandem_data PUBLIC tandem::core PRIVATE hdf5::hdf5)
endif()

if(TANDEM_WITH_SIM)
  find_package(mujoco REQUIRED)
  find_package(PNG REQUIRED)
  find_library(OSMESA_LIBRARY OSMesa REQUIRED)
  add_library(tandem_sim
    src/sim/abstract_assembly.cpp
    src/sim/abstract_assembly_teleoperator.cpp
    src/sim/cartesian_tracker.cpp
    src/sim/collaborator.cpp
    src/sim/env.cpp
    src/sim/events.cpp
    src/sim/mini_chair.cpp
    src/sim/handover_teleoperator.cpp
    src/sim/profile.cpp
    src/sim/radio.cpp
    src/sim/recorder.cpp
    src/sim/renderer.cpp
    src/sim/scene.cpp
    src/sim/task.cpp
    src/sim/teleoperator.cpp
  )
  add_library(tandem::sim ALIAS tandem_sim)
  target_link_libraries(tandem_sim PUBLIC tandem::core mujoco::mujoco PRIVATE PNG::PNG ${OSMESA_LIBRARY})
  target_include_directories(tandem_sim PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()

if(TANDEM_WITH_TORCH AND TANDEM_WITH_HDF5)
  find_package(Torch REQUIRED)
  find_package(yaml-cpp REQUIRED)
  add_library(tandem_policy
    src/policy/checkpoint.cpp
    src/policy/networks.cpp
    src/policy/policy.cpp
    src/policy/policy_config.cpp
    src/policy/threads.cpp
    src/policy/trainer.cpp
  )
  add_library(tandem::policy ALIAS tandem_policy)
  target_link_libraries(tandem_policy PUBLIC tandem::data ${TORCH_LIBRARIES} PRIVATE yaml-cpp ${CMAKE_DL_LIBS})
endif()

if(TARGET tandem::policy AND TARGET tandem::sim)
  add_library(tandem_study
    src/study/data_budget_study.cpp
    src/study/false_commitment_study.cpp
    src/study/jerk_study.cpp
    src/study/local_policy.cpp
    src/study/models_speed_study.cpp
    src/study/report_page.cpp
    src/study/rollout.cpp
    src/study/study_shards.cpp
    src/study/study_trials.cpp
    src/study/svg_plot.cpp
    src/study/user_study.cpp
  )
  add_library(tandem::study ALIAS tandem_study)
  target_link_libraries(tandem_study PUBLIC tandem::policy tandem::sim)
endif()

if(TANDEM_WITH_SERVER AND TARGET tandem::study)
  find_package(msgpack REQUIRED CONFIG)
  find_package(Boost 1.74 REQUIRED)
  find_package(Threads REQUIRED)
  add_library(tandem_serve
    src/serve/msgpack_numpy.cpp
    src/serve/observation_schema.cpp
    src/serve/policy_server.cpp
    src/serve/remote_policy.cpp
    src/serve/served_policy.cpp
    src/serve/session.cpp
  )
  add_library(tandem::serve ALIAS tandem_serve)
  target_link_libraries(tandem_serve PUBLIC tandem::study PRIVATE msgpackc-cxx Boost::headers Threads::Threads)
  # msgpack-cxx only for its parser here; Boost.Asio/Beast are header-only in 1.74
  target_compile_definitions(tandem_serve PRIVATE BOOST_ASIO_NO_DEPRECATED)
endif()

if(TANDEM_BUILD_TOOLS)
  add_subdirectory(tools/tandem)
endif()

if(TANDEM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(TANDEM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
