cmake_minimum_required(VERSION 3.18)
project(grpo VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Online GRPO emotion manager for human-robot dialogue")

# Tests, apps and benchmarks are on by default only when grpo is the top-level project.
set(GRPO_STANDALONE OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(GRPO_STANDALONE ON)
endif()
option(GRPO_BUILD_TESTS "Build the grpo test suite" ${GRPO_STANDALONE})
option(GRPO_BUILD_APPS "Build the grpo command-line tool" ${GRPO_STANDALONE})
option(GRPO_BUILD_BENCHMARKS "Build the grpo benchmarks" OFF)
option(GRPO_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" OFF)
option(GRPO_BUILD_FUZZERS "Build the libFuzzer targets of fuzz/ (clang; see scripts/fuzz-check)" OFF)
# The online loop's test hooks (GRPO_TEST_KILL_AT, GRPO_TEST_SLOW_UPDATE_MS, GRPO_TEST_POISON_UPDATE;
# src/online/fault_points.hpp): in the library only when asked for, which the test suite does.
option(GRPO_FAULT_POINTS "Compile the online loop's test hooks (GRPO_TEST_* variables) into the library" ${GRPO_BUILD_TESTS})
if(GRPO_BUILD_TESTS AND NOT GRPO_FAULT_POINTS)
  message(FATAL_ERROR "the tests kill, slow and poison the online loop through its test hooks: "
                      "-DGRPO_FAULT_POINTS=ON, or -DGRPO_BUILD_TESTS=OFF")
endif()
set(GRPO_SANITIZE "" CACHE STRING "Build everything with -fsanitize=VALUE (thread, or address,undefined); see scripts/tsan-check")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

if(GRPO_SANITIZE)
  # Debug information and optimisation come from the build type: the check scripts use -O1 -g1
  # (line tables for the reports' stacks), which gcc compiles twice as fast as -O2 -g.
  add_compile_options(-fsanitize=${GRPO_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${GRPO_SANITIZE})
endif()
if(GRPO_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "GRPO_BUILD_FUZZERS needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)  # coverage for the fuzzers, in everything they link
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
# Build speed (docs/reliability.md, CI): a compiler cache when installed, precompiled headers,
# unity batches.
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(CompilerCache)
include(PrecompiledHeaders)
include(UnityBatches)

find_package(Torch REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SPM REQUIRED IMPORTED_TARGET sentencepiece)

function(grpo_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(GRPO_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# ---------------------------------------------------------------------------------------------
# grpo_spm: the only code that links Debian's libsentencepiece. It is a MODULE with a C interface
# that grpo_core loads at run time with RTLD_DEEPBIND, because libsentencepiece's bundled
# protobuf-lite clashes with the one libtorch loads (see docs/architecture.md).
add_library(grpo_spm MODULE src/text/spm_module.cpp)
target_compile_features(grpo_spm PRIVATE cxx_std_17)
target_include_directories(grpo_spm PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(grpo_spm PRIVATE PkgConfig::SPM)
set_target_properties(grpo_spm PROPERTIES CXX_VISIBILITY_PRESET hidden PREFIX "lib")
grpo_set_warnings(grpo_spm)

set(GRPO_SPM_INSTALL_PATH "${CMAKE_INSTALL_FULL_LIBDIR}/grpo/$<TARGET_FILE_NAME:grpo_spm>")

# ---------------------------------------------------------------------------------------------
# grpo_core (grpo::core): everything that does not need libtorch: file formats, configs, the
# tokenizer. Parsers live here so that fuzzers and small tools do not pay for libtorch.
# The module's paths go to the one file that loads it: an absolute path in every unit's flags would
# keep the compiler cache from sharing them between clones (cmake/CompilerCache.cmake);
# it is compiled on its own, outside the unity batches.
set_source_files_properties(src/text/spm_library.cpp PROPERTIES COMPILE_DEFINITIONS
  "GRPO_SPM_BUILD_PATH=\"$<TARGET_FILE:grpo_spm>\";GRPO_SPM_INSTALL_PATH=\"${GRPO_SPM_INSTALL_PATH}\"")
# The tokenizer sources (everything under src/text except the sentencepiece module).
file(GLOB GRPO_TEXT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/text/*.cpp)
list(FILTER GRPO_TEXT_SOURCES EXCLUDE REGEX "spm_module\\.cpp$")
# Labels, dialogue data sets, the synthetic generator, baselines and metrics.
file(GLOB GRPO_DATA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/data/*.cpp)
# Its units are small (2-3 s each, most of it nlohmann/json's templates), so they are compiled in
# unity batches (cmake/UnityBatches.cmake) like the tests and the subcommands.
add_library(grpo_core STATIC)
grpo_unity_batches(grpo_core ${CMAKE_CURRENT_SOURCE_DIR}/src
  src/io/safetensors.cpp
  src/io/file_util.cpp
  src/io/token_batch_json.cpp
  src/io/curve_certificate.cpp
  src/io/child_process.cpp
  src/model/config.cpp
  src/model/model_dir.cpp
  src/online/protocol.cpp
  src/online/interaction_log.cpp
  src/online/checkpoint_store.cpp
  src/online/state_lock.cpp
  src/study/design.cpp
  src/study/questionnaire.cpp
  src/study/wilcoxon.cpp
  src/online/tutor.cpp
  src/online/bandits.cpp
  src/online/update_thread.cpp
  src/online/learner_state.cpp
  src/online/protocol_child.cpp
  src/online/shard.cpp
  src/online/log_records.cpp
  src/online/log_scan.cpp
  src/online/manager_options.cpp
  src/rl/choices.cpp
  src/robot/behavior.cpp
  src/robot/behavior_library.cpp
  src/robot/executor.cpp
  src/robot/retico_wire.cpp
  src/robot/spoken_feedback.cpp
  src/robot/responder.cpp
  src/robot/command.cpp
  src/robot/cozmo_commands.cpp
  ${GRPO_TEXT_SOURCES}
  ${GRPO_DATA_SOURCES}
)
add_library(grpo::core ALIAS grpo_core)
target_compile_features(grpo_core PUBLIC cxx_std_17)
target_include_directories(grpo_core
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# nlohmann_json is public: include/grpo/online/interaction_log.hpp takes and returns nlohmann::json.
target_link_libraries(grpo_core PUBLIC nlohmann_json::nlohmann_json PRIVATE ${CMAKE_DL_LIBS})
add_dependencies(grpo_core grpo_spm)
set_target_properties(grpo_core PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME core)
grpo_set_warnings(grpo_core)
grpo_precompile_headers(grpo_core CORE)

# ---------------------------------------------------------------------------------------------
# grpo_reports (grpo::reports): the reports `grpo report` renders (a session log's, a study's:
# Markdown, HTML with SVG charts, JSON). Torch-free like grpo::core, and out of it: a robot links
# grpo::core and grpo::grpo without them.
add_library(grpo_reports STATIC
  src/online/report.cpp
  src/study/study_report.cpp
  src/detail/report_table.cpp
)
add_library(grpo::reports ALIAS grpo_reports)
target_compile_features(grpo_reports PUBLIC cxx_std_17)
target_include_directories(grpo_reports
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(grpo_reports PUBLIC grpo_core)
set_target_properties(grpo_reports PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME reports)
grpo_set_warnings(grpo_reports)

# ---------------------------------------------------------------------------------------------
# grpo (grpo::grpo): the torch-level library (modules, tensors) and the torch-free facade.
# In unity batches of GRPO_UNITY_BATCH_LIBRARY sources (8; 0 = one unit per source, for a tree that
# is edited in: cmake/UnityBatches.cmake).
if(NOT GRPO_UNITY_BATCH_LIBRARY MATCHES "^[0-9]+$")
  message(FATAL_ERROR "GRPO_UNITY_BATCH_LIBRARY=${GRPO_UNITY_BATCH_LIBRARY}: expected a number of sources (0: no batches)")
endif()
set(GRPO_LIBRARY_SOURCES
  src/io/tensor_io.cpp
  src/nn/lora.cpp
  src/nn/linear.cpp
  src/nn/packed_linear.cpp
  src/model/deberta.cpp
  src/model/layer_across.cpp
  src/model/weights.cpp
  src/runtime.cpp
  src/encoder.cpp
  src/online/emotion_manager.cpp
  src/online/manager_updates.cpp
  src/online/state_restore.cpp
  src/online/turn.cpp
  src/online/dialogue_book.cpp
  src/online/update_step.cpp
  src/online/session.cpp
  src/online/service.cpp
  src/study/blind_session.cpp
  src/online/decision_priority.cpp
  src/online/shared_base.cpp
  src/online/trainable_state.cpp
  src/online/simulation.cpp
)
file(GLOB GRPO_TORCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/policy/*.cpp
                                                ${CMAKE_CURRENT_SOURCE_DIR}/src/train/*.cpp
                                                ${CMAKE_CURRENT_SOURCE_DIR}/src/rl/*.cpp)
list(FILTER GRPO_TORCH_SOURCES EXCLUDE REGEX "src/rl/choices\\.cpp$")  # torch-free: in grpo_core
# Only the files that include the hooks see the switch (the other objects stay the same, cached;
# set before the batches, which leave such files a unit of their own).
set_source_files_properties(src/online/manager_updates.cpp src/online/update_step.cpp PROPERTIES
  COMPILE_DEFINITIONS "GRPO_FAULT_POINTS=$<BOOL:${GRPO_FAULT_POINTS}>")
add_library(grpo STATIC)
grpo_unity_batches(grpo ${CMAKE_CURRENT_SOURCE_DIR}/src BATCH ${GRPO_UNITY_BATCH_LIBRARY}
                   ${GRPO_LIBRARY_SOURCES} ${GRPO_TORCH_SOURCES})
add_library(grpo::grpo ALIAS grpo)
target_compile_features(grpo PUBLIC cxx_std_17)
target_include_directories(grpo
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# A system library grpo links privately: its header and library found, or configuration stops
# naming the Debian package.
function(grpo_link_system_library target name header library package)
  find_path(GRPO_${name}_INCLUDE_DIR ${header})
  find_library(GRPO_${name}_LIBRARY ${library})
  if(NOT GRPO_${name}_INCLUDE_DIR OR NOT GRPO_${name}_LIBRARY)
    message(FATAL_ERROR "${name} not found (Debian: apt-get install ${package}; scripts/install-deps does it)")
  endif()
  target_include_directories(${target} SYSTEM PRIVATE ${GRPO_${name}_INCLUDE_DIR})
  target_link_libraries(${target} PRIVATE ${GRPO_${name}_LIBRARY})
endfunction()
# oneDNN, the library libtorch itself runs on: grpo calls it directly to keep frozen weights in its
# blocked layout (src/nn/packed_linear.cpp).
grpo_link_system_library(grpo DNNL oneapi/dnnl/dnnl.hpp dnnl libdnnl-dev)
# Gloo's headers: libtorch's distributed engine (c10d's ProcessGroupGloo, which the data-parallel
# trainers join, src/train/distributed.cpp) includes them; the library comes with libtorch.
grpo_link_system_library(grpo GLOO gloo/algorithm.h gloo libgloo-dev)
target_link_libraries(grpo PUBLIC grpo_core ${TORCH_LIBRARIES} Threads::Threads
                           PRIVATE nlohmann_json::nlohmann_json)
set_target_properties(grpo PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME grpo)
grpo_set_warnings(grpo)
grpo_precompile_headers(grpo TORCH)

# ---------------------------------------------------------------------------------------------
# The executables' precompiled libtorch header (not PIC, unlike the library's): grpo_perf, the
# apps and, outside sanitizer builds, the tests reuse it.
if(GRPO_PCH AND (GRPO_BUILD_APPS OR GRPO_BUILD_BENCHMARKS OR GRPO_BUILD_TESTS))
  grpo_add_pch_host(grpo_pch_torch_exe TORCH LINK grpo)
endif()
if(GRPO_BUILD_APPS OR GRPO_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(GRPO_BUILD_APPS)
  find_package(CLI11 REQUIRED)
  find_package(cppzmq REQUIRED)  # grpo serve, grpo-robot and their tests
  add_subdirectory(apps)
endif()
if(GRPO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GRPO_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# ---------------------------------------------------------------------------------------------
# Install and export: find_package(grpo) then target_link_libraries(app PRIVATE grpo::grpo).
install(DIRECTORY include/grpo DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS grpo_core grpo_reports grpo EXPORT grpoTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS grpo_spm LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/grpo)
install(EXPORT grpoTargets NAMESPACE grpo:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/grpo)
configure_package_config_file(cmake/grpoConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/grpoConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/grpo)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/grpoConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/grpoConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/grpoConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/grpo)
