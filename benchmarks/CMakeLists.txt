# `grpo bench` (performance.cpp) is part of the grpo command line; the stand-alone benchmarks below
# measure, and are built only with -DGRPO_BUILD_BENCHMARKS=ON.
add_library(grpo_perf STATIC performance.cpp)
target_include_directories(grpo_perf PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(grpo_perf PUBLIC grpo nlohmann_json::nlohmann_json)
grpo_set_warnings(grpo_perf)
grpo_precompile_headers(grpo_perf REUSE_FROM grpo_pch_torch_exe)
if(NOT GRPO_BUILD_BENCHMARKS)
  return()
endif()

add_executable(grpo_bench_encoder encoder_forward.cpp)
target_link_libraries(grpo_bench_encoder PRIVATE grpo)
grpo_set_warnings(grpo_bench_encoder)

# Online adaptation against the simulated tutors (datasets/tutors), with and without adaptation.
add_executable(grpo_bench_adaptation adaptation.cpp)
target_link_libraries(grpo_bench_adaptation PRIVATE grpo grpo_reports)
grpo_set_warnings(grpo_bench_adaptation)
