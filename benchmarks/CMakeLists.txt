# Benchmarks are not tests: they measure, and are built only with -DGRPO_BUILD_BENCHMARKS=ON.
add_executable(grpo_bench_encoder encoder_forward.cpp)
target_link_libraries(grpo_bench_encoder PRIVATE grpo)
grpo_set_warnings(grpo_bench_encoder)

# Online adaptation against the simulated tutors (datasets/tutors), with and without adaptation.
add_executable(grpo_bench_adaptation adaptation.cpp)
target_link_libraries(grpo_bench_adaptation PRIVATE grpo)
grpo_set_warnings(grpo_bench_adaptation)
