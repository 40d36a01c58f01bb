find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
add_executable(rigsolve_cli
  src/main.cc src/cli_util.cc src/posing.cc src/cmd_info.cc src/cmd_pose.cc src/cmd_convert.cc src/cmd_demo.cc src/cmd_skin_weights.cc src/cmd_ik.cc
  src/cmd_fit_pose.cc src/cmd_fit_weights.cc src/cmd_decompose.cc src/fit_report.cc)
set_target_properties(rigsolve_cli PROPERTIES OUTPUT_NAME rigsolve)
target_link_libraries(rigsolve_cli PRIVATE rigsolve::rigsolve CLI11::CLI11 nlohmann_json::nlohmann_json)
install(TARGETS rigsolve_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
