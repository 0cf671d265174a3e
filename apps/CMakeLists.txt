# The `grpo` command line: one binary, one thin file per subcommand, compiled in unity batches
# (cmake/UnityBatches.cmake: most of a subcommand's compile time is CLI11's and libtorch's templates,
# which a batch instantiates once).
# The source tree's path (the default encoder, grpo-robot's behaviours) is compiled into
# tree_paths.cpp alone, without libtorch or a precompiled header, so that a clone in another folder
# compiles that one small unit and takes every other from the compiler cache.
set_source_files_properties(tree_paths.cpp PROPERTIES
  COMPILE_DEFINITIONS GRPO_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SKIP_PRECOMPILE_HEADERS ON)
add_executable(grpo_cli main.cpp tree_paths.cpp)
grpo_unity_batches(grpo_cli ${CMAKE_CURRENT_SOURCE_DIR}
  encode_command.cpp
  info_command.cpp
  synth_command.cpp
  pretrain_command.cpp
  sft_command.cpp
  eval_command.cpp
  train_command.cpp
  default_model_command.cpp
  online_command.cpp
  tutor_command.cpp
  simulate_command.cpp
  report_command.cpp
  study_command.cpp
  bench_command.cpp
  serve_command.cpp
  route_command.cpp
  load_command.cpp
  keygen_command.cpp
  launch_command.cpp
)
set_target_properties(grpo_cli PROPERTIES OUTPUT_NAME grpo)
target_link_libraries(grpo_cli PRIVATE grpo grpo_reports grpo_perf CLI11::CLI11 nlohmann_json::nlohmann_json cppzmq)
grpo_set_warnings(grpo_cli)
grpo_precompile_headers(grpo_cli REUSE_FROM grpo_pch_torch_exe)
install(TARGETS grpo_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The robot pipeline example (docs/robot.md): Retico/ZeroMQ in, pycozmo commands out.
add_executable(grpo_robot robot_pipeline/main.cpp tree_paths.cpp)
set_target_properties(grpo_robot PROPERTIES OUTPUT_NAME grpo-robot)
target_link_libraries(grpo_robot PRIVATE grpo CLI11::CLI11 nlohmann_json::nlohmann_json cppzmq)
grpo_set_warnings(grpo_robot)
grpo_precompile_headers(grpo_robot REUSE_FROM grpo_pch_torch_exe)
install(TARGETS grpo_robot RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
