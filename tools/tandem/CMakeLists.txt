find_package(CLI11 REQUIRED)

add_executable(tandem
  main.cpp
  basins_command.cpp
  demo_command.cpp
  drift_command.cpp
  jerk_command.cpp
  progress.cpp
  safety_options.cpp
)
target_link_libraries(tandem PRIVATE tandem::control tandem::metrics tandem::steering CLI11::CLI11)

if(TANDEM_WITH_HDF5)
  target_sources(tandem PRIVATE dataset_command.cpp)
  target_link_libraries(tandem PRIVATE tandem::data)
  target_compile_definitions(tandem PRIVATE TANDEM_WITH_HDF5)
endif()
if(TARGET tandem::sim)
  target_sources(tandem PRIVATE record_command.cpp render_command.cpp)
  target_link_libraries(tandem PRIVATE tandem::sim)
  target_compile_definitions(tandem PRIVATE TANDEM_WITH_SIM)
endif()
if(TARGET tandem::policy)
  target_sources(tandem PRIVATE train_command.cpp launch.cpp sample_command.cpp evaluate_command.cpp
                                steering_options.cpp)
  target_link_libraries(tandem PRIVATE tandem::policy)
  target_compile_definitions(tandem PRIVATE TANDEM_WITH_TORCH)
endif()
if(TARGET tandem::study)
  target_sources(tandem PRIVATE policy_source.cpp rollout_command.cpp run_command.cpp
                                study_command.cpp)
  target_link_libraries(tandem PRIVATE tandem::study)
endif()
if(TARGET tandem::serve)
  target_sources(tandem PRIVATE serve_command.cpp)
  target_link_libraries(tandem PRIVATE tandem::serve)
  target_compile_definitions(tandem PRIVATE TANDEM_WITH_SERVER)
endif()
