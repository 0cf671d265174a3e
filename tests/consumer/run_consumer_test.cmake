# Installs the grpo build tree into a scratch prefix, then configures, builds and runs
# tests/consumer against that prefix only. Invoked by ctest (see tests/CMakeLists.txt).
foreach(var GRPO_BINARY_DIR CONSUMER_SOURCE_DIR WORK_DIR FIXTURES_DIR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_consumer_test.cmake needs -D${var}=...")
  endif()
endforeach()

file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)

function(run)
  execute_process(COMMAND ${ARGV} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (${rc}): ${ARGV}")
  endif()
endfunction()

run(${CMAKE_COMMAND} --install ${GRPO_BINARY_DIR} --prefix ${prefix})
run(${CMAKE_COMMAND} -S ${CONSUMER_SOURCE_DIR} -B ${WORK_DIR}/build -DCMAKE_BUILD_TYPE=Release
    -DCMAKE_PREFIX_PATH=${prefix})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
file(GLOB module ${prefix}/lib*/grpo/libgrpo_spm.so)
if(NOT module)
  message(FATAL_ERROR "the install tree has no lib/grpo/libgrpo_spm.so")
endif()
# The installed sentencepiece module, not the build tree's.
run(${CMAKE_COMMAND} -E env GRPO_SPM_MODULE=${module} ${WORK_DIR}/build/consumer ${FIXTURES_DIR}/deberta ${WORK_DIR}/run)
