# libFuzzer targets for the parsers (docs/reliability.md). They link grpo_core only, never libtorch:
# configured by scripts/fuzz-check with clang, -DGRPO_BUILD_FUZZERS=ON and -DGRPO_SANITIZE=address,undefined.
set(GRPO_FUZZERS safetensors config protocol dataset behavior state)
add_custom_target(grpo_fuzzers)
foreach(name IN LISTS GRPO_FUZZERS)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(fuzz_${name} PRIVATE grpo_core)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(grpo_fuzzers fuzz_${name})
endforeach()
