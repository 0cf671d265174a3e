find_package(doctest REQUIRED)
include(HeaderCheck)

# Fixtures live in the repository (tests/fixtures) so that a fresh clone's tests have them. The
# tree's path is compiled into test_paths.cpp alone (grpo::test::source_dir()), without the
# precompiled header, so that every other test file compiles to the same object in any clone
# (cmake/CompilerCache.cmake) and the one that cannot takes a fraction of a second.
set_source_files_properties(test_paths.cpp PROPERTIES COMPILE_DEFINITIONS "GRPO_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\"" SKIP_PRECOMPILE_HEADERS ON)
set(GRPO_FIXTURES_DIR ${CMAKE_CURRENT_SOURCE_DIR}/fixtures)  # for the test scripts' command lines

# One process per test binary (not one per doctest case): every process linked to libtorch pays
# about 0.6 s at start. `ctest --output-on-failure` shows doctest's own report on failure.
# The test files are compiled in unity batches (cmake/UnityBatches.cmake) and, in the optimised
# build types, at -O1: the code under test keeps the build type's flags, and doctest's large test
# functions cost gcc at -O3 a quarter more for nothing a test needs (-O1 still takes the -O3
# precompiled header: both define __OPTIMIZE__).
function(grpo_add_test_binary name)
  file(GLOB sources CONFIGURE_DEPENDS ${ARGN})
  add_executable(${name} doctest_main.cpp)
  grpo_unity_batches(${name} ${CMAKE_CURRENT_SOURCE_DIR} test_paths.cpp ${sources})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(${name} PRIVATE doctest::doctest nlohmann_json::nlohmann_json)
  grpo_set_warnings(${name})
  if(NOT GRPO_SANITIZE)
    target_compile_options(${name} PRIVATE $<$<OR:$<CONFIG:Release>,$<CONFIG:RelWithDebInfo>>:-O1>)
  else()
    # doctest's checks make very large test functions, which gcc's sanitizer passes compile slowly
    # when optimising (test_study.cpp: 102 s at -O2 -g, 21 s at -O0): the code under test keeps
    # the build type's flags.
    target_compile_options(${name} PRIVATE -O0)
  endif()
  # GRPO_TEST_ARGS_<name>: extra doctest arguments of its ctest entry (e.g. cases left to another entry).
  add_test(NAME ${name} COMMAND ${name} --no-intro --force-colors=0 ${GRPO_TEST_ARGS_${name}})
endfunction()

# The test files' precompiled headers. Under a sanitizer the test files are compiled at -O0 (see
# grpo_add_test_binary), so they get hosts of their own; otherwise the torch-level tests share the
# executables' (same flags). A host, not one of the test binaries, so that a sanitizer script that
# builds some test binaries builds no other.
set(GRPO_TEST_PCH_OPTIONS)
if(GRPO_SANITIZE)
  set(GRPO_TEST_PCH_OPTIONS -O0)
endif()
if(GRPO_PCH)
  grpo_add_pch_host(grpo_pch_core_tests CORE LINK grpo_core OPTIONS ${GRPO_TEST_PCH_OPTIONS})
  if(TARGET grpo_pch_torch_exe AND NOT GRPO_SANITIZE)
    set(GRPO_PCH_TORCH_TESTS grpo_pch_torch_exe)
  else()
    grpo_add_pch_host(grpo_pch_torch_tests TORCH LINK grpo OPTIONS ${GRPO_TEST_PCH_OPTIONS})
    set(GRPO_PCH_TORCH_TESTS grpo_pch_torch_tests)
  endif()
endif()
# grpo_test_headers(TARGET CORE|TORCH): TARGET takes the test host's precompiled header of the set.
function(grpo_test_headers target set)
  if(set STREQUAL "CORE")
    grpo_precompile_headers(${target} REUSE_FROM grpo_pch_core_tests)
  else()
    grpo_precompile_headers(${target} REUSE_FROM ${GRPO_PCH_TORCH_TESTS})
  endif()
endfunction()

# Every public header compiles on its own (no precompiled headers there).
grpo_add_header_check(grpo_header_check grpo ${PROJECT_SOURCE_DIR}/include/grpo)

# Torch-free tests: file formats, configs, tokenizer (starts in milliseconds).
grpo_add_test_binary(grpo_core_tests ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/crash/crash_states.cpp)
target_link_libraries(grpo_core_tests PRIVATE grpo_core grpo_reports)
# test_report_table.cpp tests the reports' private table model (src/detail/report_table.hpp).
target_include_directories(grpo_core_tests PRIVATE ${PROJECT_SOURCE_DIR}/src)
grpo_test_headers(grpo_core_tests CORE)

# Torch-level tests: encoder parity, weights, the facade.
grpo_add_test_binary(grpo_tests ${CMAKE_CURRENT_SOURCE_DIR}/torch/*.cpp)
target_link_libraries(grpo_tests PRIVATE grpo)
grpo_test_headers(grpo_tests TORCH)
if(TARGET grpo_cli)  # the CLI tests fail loudly without it
  set_tests_properties(grpo_tests PROPERTIES ENVIRONMENT "GRPO_CLI=$<TARGET_FILE:grpo_cli>")
endif()

# An external CMake project, configured against the install tree of this build, links grpo::grpo,
# loads the fixture model and tokenizes a sentence through the installed library.
add_test(NAME consumer_project
  COMMAND ${CMAKE_COMMAND}
    -DGRPO_BINARY_DIR=${PROJECT_BINARY_DIR}
    -DCONSUMER_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work
    -DFIXTURES_DIR=${GRPO_FIXTURES_DIR}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer_test.cmake)
set_tests_properties(consumer_project PROPERTIES TIMEOUT 900)

# One small trained model shared by the tests that need one (a CTest fixture, built once).
if(TARGET grpo_cli)
  set(GRPO_TEST_MODEL_DIR ${CMAKE_CURRENT_BINARY_DIR}/shared-default-model)
  add_test(NAME default_model_build
    COMMAND ${PROJECT_SOURCE_DIR}/scripts/test-model $<TARGET_FILE:grpo_cli> ${GRPO_TEST_MODEL_DIR} --force)
  set_tests_properties(default_model_build PROPERTIES FIXTURES_SETUP default_model TIMEOUT 600)
  add_test(NAME cli_trained_model
    COMMAND ${CMAKE_COMMAND} -DGRPO_CLI=$<TARGET_FILE:grpo_cli> -DMODEL_DIR=${GRPO_TEST_MODEL_DIR}
            -DTEST_MODEL=${PROJECT_SOURCE_DIR}/scripts/test-model
            -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/cli_trained_model_work
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/trained_model_test.cmake)
  set_tests_properties(cli_trained_model PROPERTIES FIXTURES_REQUIRED default_model TIMEOUT 600)
  # The committed pretrained encoder is what its README says (sums, corpus, a rebuilt prefix).
  add_test(NAME pretrained_encoder_rebuild
    COMMAND ${CMAKE_COMMAND} -DGRPO_CLI=$<TARGET_FILE:grpo_cli> -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
            -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/pretrained_rebuild_work
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/pretrained_rebuild_test.cmake)
  set_tests_properties(pretrained_encoder_rebuild PROPERTIES TIMEOUT 600)
  # grpo bench at the tiny shape, its session included, within a time bound (it once hung).
  add_test(NAME cli_bench_tiny
    COMMAND ${CMAKE_COMMAND} -DGRPO_CLI=$<TARGET_FILE:grpo_cli> -DMODEL_DIR=${GRPO_TEST_MODEL_DIR}
            -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/cli_bench_work
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/bench_test.cmake)
  set_tests_properties(cli_bench_tiny PROPERTIES FIXTURES_REQUIRED default_model TIMEOUT 300)
endif()

# The online loop on the shared trained model: in process (learning, concurrency, state) and through
# the CLI (the JSONL protocol, fault injection with SIGKILL).
if(TARGET grpo_cli)
  # The crash-state exploration (about a minute) is an entry of its own, so that ctest -j2 runs it
  # beside the rest of the online tests.
  set(GRPO_TEST_ARGS_grpo_online_tests "--test-case-exclude=crash states*")
  grpo_add_test_binary(grpo_online_tests ${CMAKE_CURRENT_SOURCE_DIR}/online/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/crash/crash_states.cpp)
  add_test(NAME grpo_crash_states COMMAND grpo_online_tests --no-intro --force-colors=0 "--test-case=crash states*")
  target_link_libraries(grpo_online_tests PRIVATE grpo)
  grpo_test_headers(grpo_online_tests TORCH)
  set(grpo_online_env "GRPO_CLI=$<TARGET_FILE:grpo_cli>;GRPO_TEST_MODEL_DIR=${GRPO_TEST_MODEL_DIR}")
  # The crash-state exploration records grpo online's file operations through an LD_PRELOAD
  # library (tests/crash/fs_recorder.cpp). A sanitizer's runtime must come first in a process, so
  # under a sanitizer it is not built and that test says it was skipped.
  if(NOT GRPO_SANITIZE)
    add_library(grpo_fs_recorder SHARED crash/fs_recorder.cpp)
    target_link_libraries(grpo_fs_recorder PRIVATE ${CMAKE_DL_LIBS})
    grpo_set_warnings(grpo_fs_recorder)
    add_dependencies(grpo_online_tests grpo_fs_recorder)
    list(APPEND grpo_online_env "GRPO_FS_RECORDER=$<TARGET_FILE:grpo_fs_recorder>")
  endif()
  set_tests_properties(grpo_online_tests grpo_crash_states PROPERTIES
    FIXTURES_REQUIRED default_model TIMEOUT 900
    ENVIRONMENT "${grpo_online_env}")
endif()

# The robot pipeline (grpo-robot) and the ZeroMQ service (grpo serve), each as a separate process
# driven over stdin and loopback ZeroMQ, on the shared trained model.
if(TARGET grpo_cli AND TARGET grpo_robot)
  grpo_add_test_binary(grpo_robot_tests ${CMAKE_CURRENT_SOURCE_DIR}/robot/*.cpp)
  target_link_libraries(grpo_robot_tests PRIVATE grpo_core cppzmq)
  grpo_test_headers(grpo_robot_tests CORE)
  set_tests_properties(grpo_robot_tests PROPERTIES
    FIXTURES_REQUIRED default_model TIMEOUT 900
    ENVIRONMENT "GRPO_CLI=$<TARGET_FILE:grpo_cli>;GRPO_ROBOT=$<TARGET_FILE:grpo_robot>;GRPO_TEST_MODEL_DIR=${GRPO_TEST_MODEL_DIR}")
endif()

# One libtorch thread per test: `ctest -j2` runs two tests at once on the two cores, and two
# processes of two OpenMP threads each on two cores spin against each other (the shared model's
# build took 150 s next to grpo_tests instead of 22 s alone). A test that wants more sets its own.
get_property(grpo_all_tests DIRECTORY PROPERTY TESTS)
foreach(t IN LISTS grpo_all_tests)
  set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT OMP_NUM_THREADS=1)
endforeach()
