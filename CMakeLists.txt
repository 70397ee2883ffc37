cmake_minimum_required(VERSION 3.25)
project(tandem VERSION 0.1.0 LANGUAGES C CXX)  # C: FindHDF5 probes with a C compiler

# Components. core, control, steering and metrics need only header libraries and fmt; each heavy
# component (HDF5 data, LibTorch policy, MuJoCo simulator, server) has its own TANDEM_WITH_* option.
option(TANDEM_BUILD_TOOLS "Build the tandem command-line tool" ON)
option(TANDEM_BUILD_TESTS "Build the unit and oracle tests" ON)
option(TANDEM_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(TANDEM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TANDEM_WITH_SIM "Build the MuJoCo simulator (libmujoco-dev, libosmesa6-dev, libpng-dev, libavcodec-dev)" ON)
option(TANDEM_WITH_HDF5 "Build HDF5 dataset reading and writing (libhdf5-dev)" ON)
option(TANDEM_WITH_TORCH "Build the LibTorch policies (libtorch-dev; CPU or CUDA builds)" ON)
option(TANDEM_WITH_SERVER "Build the openpi-protocol server, tandem serve" ON)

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

# One library per module folder; a module links only the modules below it:
#   core <- control, metrics, steering <- data (HDF5) <- policy (LibTorch), sim (MuJoCo)
#   policy <- wire (openpi protocol) <- runtime (controller, Robot, RemotePolicy) <- study (with sim),
#   serve (no sim)
function(tandem_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(tandem_${name} ${ARG_SOURCES})
  add_library(tandem::${name} ALIAS tandem_${name})
  target_link_libraries(tandem_${name} PUBLIC ${ARG_PUBLIC} PRIVATE ${ARG_PRIVATE})
endfunction()

tandem_module(core
  SOURCES
    src/core/action.cpp
    src/core/atomic_file.cpp
    src/core/csv.cpp
    src/core/min_jerk.cpp
    src/core/random.cpp
    src/core/robot_state.cpp
    src/core/statistics.cpp
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
target_include_directories(tandem_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_definitions(tandem_core PUBLIC TANDEM_VERSION="${PROJECT_VERSION}")

tandem_module(control
  SOURCES src/control/aligner.cpp src/control/executor.cpp src/control/safety_filter.cpp
  PUBLIC tandem::core)
tandem_module(metrics
  SOURCES src/metrics/jerk.cpp src/metrics/kde.cpp src/metrics/path.cpp
  PUBLIC tandem::core)
tandem_module(steering
  SOURCES
    src/steering/basin_pull.cpp
    src/steering/basins.cpp
    src/steering/bid.cpp
    src/steering/fk_steering.cpp
    src/steering/meanshift.cpp
    src/steering/mixture_flow_sampler.cpp
    src/steering/reward.cpp
    src/steering/rtc.cpp
    src/steering/sampler.cpp
    src/steering/waiting_frames.cpp
  PUBLIC tandem::core)

if(TANDEM_WITH_HDF5)
  find_package(HDF5 REQUIRED COMPONENTS C)
  tandem_module(data
    SOURCES
      src/data/dataset.cpp
      src/data/episode.cpp
      src/data/image_cache.cpp
      src/data/leakage.cpp
      src/data/normalizer.cpp
      src/data/windows.cpp
    PUBLIC tandem::core
    PRIVATE hdf5::hdf5)
endif()

if(TANDEM_WITH_SIM AND TARGET tandem::data)
  find_package(mujoco REQUIRED)
  find_package(PNG REQUIRED)
  find_library(OSMESA_LIBRARY OSMesa REQUIRED)
  find_package(yaml-cpp REQUIRED)
  find_package(PkgConfig REQUIRED)
  # the report's videos: VP9 in WebM (libavcodec-dev, libavformat-dev, libswscale-dev)
  pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavcodec libavformat libavutil libswscale)
  tandem_module(sim
    SOURCES
      src/sim/abstract_assembly.cpp
      src/sim/abstract_assembly_teleoperator.cpp
      src/sim/cartesian_tracker.cpp
      src/sim/collaborator.cpp
      src/sim/env.cpp
      src/sim/events.cpp
      src/sim/execution_noise.cpp
      src/sim/mini_chair.cpp
      src/sim/handover_teleoperator.cpp
      src/sim/population.cpp
      src/sim/profile.cpp
      src/sim/radio.cpp
      src/sim/recorder.cpp
      src/sim/renderer.cpp
      src/sim/scene.cpp
      src/sim/task.cpp
      src/sim/teleoperator.cpp
      src/sim/video.cpp
    PUBLIC tandem::data mujoco::mujoco
    PRIVATE PNG::PNG yaml-cpp ${OSMESA_LIBRARY} PkgConfig::LIBAV)
  target_include_directories(tandem_sim PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()

if(TANDEM_WITH_TORCH AND TARGET tandem::data)
  find_package(Torch REQUIRED)
  find_package(yaml-cpp REQUIRED)
  tandem_module(policy
    SOURCES
      src/policy/checkpoint.cpp
      src/policy/chunk_codec.cpp
      src/policy/ddim_sampler.cpp
      src/policy/distributed.cpp
      src/policy/flow_sampler.cpp
      src/policy/forward_batch.cpp
      src/policy/networks.cpp
      src/policy/noise_schedule.cpp
      src/policy/policy.cpp
      src/policy/policy_config.cpp
      src/policy/row_linear.cpp
      src/policy/threads.cpp
      src/policy/trainer.cpp
    PUBLIC tandem::data tandem::steering ${TORCH_LIBRARIES}
    PRIVATE yaml-cpp ${CMAKE_DL_LIBS})

  # the wire protocol and RemotePolicy: msgpack-cxx for its parser, Boost.Asio/Beast (header-only
  # in 1.74) for the websocket client
  find_package(msgpack REQUIRED CONFIG)
  find_package(Boost 1.74 REQUIRED)
  find_package(Threads REQUIRED)
  tandem_module(wire
    SOURCES src/wire/msgpack_numpy.cpp src/wire/observation_schema.cpp
    PUBLIC tandem::policy
    PRIVATE msgpackc-cxx)
  tandem_module(runtime
    SOURCES src/runtime/controller.cpp src/runtime/local_policy.cpp src/runtime/openpi_client.cpp
    src/runtime/remote_policy.cpp src/runtime/transition.cpp
    PUBLIC tandem::control tandem::policy tandem::wire Threads::Threads
    PRIVATE Boost::headers)
  target_compile_definitions(tandem_runtime PRIVATE BOOST_ASIO_NO_DEPRECATED)
endif()

if(TARGET tandem::runtime AND TARGET tandem::sim)
  tandem_module(study
    SOURCES
      src/study/data_budget_study.cpp
      src/study/false_commitment_study.cpp
      src/study/jerk_study.cpp
      src/study/models_speed_study.cpp
      src/study/people_report.cpp
      src/study/people_study.cpp
      src/study/report_page.cpp
      src/study/rollout.cpp
      src/study/sim_robot.cpp
      src/study/steering_video.cpp
      src/study/study_shards.cpp
      src/study/study_trials.cpp
      src/study/svg_plot.cpp
      src/study/transitions_study.cpp
      src/study/user_study.cpp
    PUBLIC tandem::runtime tandem::sim tandem::metrics)
endif()

# the server needs neither the simulator nor OSMesa: TANDEM_WITH_SIM=OFF builds it alone
if(TANDEM_WITH_SERVER AND TARGET tandem::runtime)
  tandem_module(serve
    SOURCES
      src/serve/best_of_n_proxy.cpp
      src/serve/inference_queue.cpp
      src/serve/policy_server.cpp
      src/serve/served_policy.cpp
      src/serve/session.cpp
    PUBLIC tandem::runtime
    PRIVATE Boost::headers Threads::Threads)
  target_compile_definitions(tandem_serve PRIVATE BOOST_ASIO_NO_DEPRECATED)

  # the claim above, checked at configure time: nothing the server links reaches the simulator
  set(todo tandem_serve)
  set(seen "")
  while(todo)
    list(POP_FRONT todo lib)
    string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" lib "${lib}")
    if(lib IN_LIST seen)
      continue()
    endif()
    list(APPEND seen "${lib}")
    if(lib MATCHES "tandem_sim|tandem::sim|mujoco|OSMesa")
      message(FATAL_ERROR "tandem_serve links ${lib}: the server must not depend on the simulator")
    endif()
    if(TARGET ${lib})
      get_target_property(aliased ${lib} ALIASED_TARGET)
      get_target_property(direct ${lib} LINK_LIBRARIES)
      get_target_property(interface ${lib} INTERFACE_LINK_LIBRARIES)
      foreach(next IN LISTS aliased direct interface)
        if(next)
          list(APPEND todo "${next}")
        endif()
      endforeach()
    endif()
  endwhile()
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
