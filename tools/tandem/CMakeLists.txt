find_package(CLI11 REQUIRED)

add_executable(tandem
  main.cpp
  basins_command.cpp
  demo_command.cpp
  drift_command.cpp
  jerk_command.cpp
)
target_link_libraries(tandem PRIVATE tandem::core CLI11::CLI11)
