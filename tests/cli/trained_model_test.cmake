# The grpo commands on the shared trained model (tests/CMakeLists.txt builds it once):
# default-model is cached on a second run, eval prints a report and JSON, sft and synth run, and bad
# input fails with one clear line.
foreach(var GRPO_CLI MODEL_DIR WORK_DIR TEST_MODEL)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "trained_model_test.cmake needs -D${var}=...")
  endif()
endforeach()
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})

function(run_ok out_var)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  set(${out_var} "${out}" PARENT_SCOPE)
endfunction()

function(run_fails expected)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc EQUAL 0)
    message(FATAL_ERROR "should have failed: ${ARGN}")
  endif()
  string(FIND "${err}" "${expected}" pos)
  if(pos EQUAL -1)
    message(FATAL_ERROR "expected '${expected}' in the error of ${ARGN}, got:\n${err}")
  endif()
endfunction()

function(expect text what)
  string(FIND "${text}" "${what}" pos)
  if(pos EQUAL -1)
    message(FATAL_ERROR "expected '${what}' in:\n${text}")
  endif()
endfunction()

# Cached: the same options (scripts/test-model) find the finished build at once.
run_ok(out ${TEST_MODEL} ${GRPO_CLI} ${MODEL_DIR})
expect("${out}" "found the default model")

run_ok(out ${GRPO_CLI} eval --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data)
expect("${out}" "accuracy")
expect("${out}" "naive Bayes baseline")
run_ok(out ${GRPO_CLI} eval --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --json)
string(JSON acc GET "${out}" policy_report accuracy)
if(acc LESS 0.3)
  message(FATAL_ERROR "the shared test model should beat chance clearly, accuracy ${acc}")
endif()
run_ok(out ${GRPO_CLI} eval --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data/test.jsonl --no-baseline)
run_ok(out ${GRPO_CLI} eval --policy ${MODEL_DIR}/policy --adapters ${MODEL_DIR}/grpo --data ${MODEL_DIR}/data)
expect("${out}" "+ adapters")
run_fails("cannot train on the 'test' split" ${GRPO_CLI} sft --data ${MODEL_DIR}/data --out ${WORK_DIR}/leak --train-splits sft,test)
run_fails("at least 200" ${GRPO_CLI} default-model --out ${WORK_DIR}/too-small --count 5)
run_fails("grpo: error: --data is required" ${GRPO_CLI} eval --policy ${MODEL_DIR}/policy)
run_fails("grpo: error: --group-size" ${GRPO_CLI} train --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --out ${WORK_DIR}/g1 --group-size 1)

# synth + sft from the command line (one short epoch on a small set).
run_ok(out ${GRPO_CLI} synth --out ${WORK_DIR}/data --count 600 --seed 9)
run_ok(out ${GRPO_CLI} sft --data ${WORK_DIR}/data --out ${WORK_DIR}/policy --preset tiny --epochs 1 --train-splits sft)
expect("${out}" "wrote ${WORK_DIR}/policy")
foreach(f config.json spm.model model.safetensors labels.json fingerprint.json metrics.json)
  if(NOT EXISTS ${WORK_DIR}/policy/${f})
    message(FATAL_ERROR "grpo sft did not write ${f}")
  endif()
endforeach()

# The default model's GRPO stage wrote PEFT-layout adapters.
foreach(f adapter_config.json adapter_model.safetensors metrics.json)
  if(NOT EXISTS ${MODEL_DIR}/grpo/${f})
    message(FATAL_ERROR "the default model has no grpo/${f}")
  endif()
endforeach()
file(READ ${MODEL_DIR}/grpo/adapter_config.json adapter_config)
string(JSON peft GET "${adapter_config}" peft_type)
if(NOT peft STREQUAL "LORA")
  message(FATAL_ERROR "adapter_config.json peft_type is ${peft}")
endif()

# Offline GRPO from the command line: a few steps, the all-classes objective and the k3 KL.
run_ok(out ${GRPO_CLI} train --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --out ${WORK_DIR}/grpo --steps 4 --batch-size 8 --eval-every 2)
expect("${out}" "mean KL to the reference")
run_ok(out ${GRPO_CLI} train --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --out ${WORK_DIR}/grpo-all --steps 3 --objective all-classes --kl k3 --scale-rewards none)
file(READ ${WORK_DIR}/grpo/metrics.json metrics)
string(JSON steps LENGTH "${metrics}" history)
if(NOT steps EQUAL 4)
  message(FATAL_ERROR "metrics.json should hold 4 steps of history, has ${steps}")
endif()

# Every draw of a run comes from --seed: the same seed twice, the same adapters byte for byte
# (their first draw included); --rslora says which PEFT versions apply it.
run_ok(out ${GRPO_CLI} train --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --out ${WORK_DIR}/seed-a --steps 1 --batch-size 4 --eval-every 0 --seed 3)
run_ok(out ${GRPO_CLI} train --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --out ${WORK_DIR}/seed-b --steps 1 --batch-size 4 --eval-every 0 --seed 3)
file(SHA256 ${WORK_DIR}/seed-a/adapter_model.safetensors seed_a)
file(SHA256 ${WORK_DIR}/seed-b/adapter_model.safetensors seed_b)
if(NOT seed_a STREQUAL seed_b)
  message(FATAL_ERROR "grpo train --seed 3 twice wrote different adapters")
endif()
execute_process(COMMAND ${GRPO_CLI} train --policy ${MODEL_DIR}/policy --data ${MODEL_DIR}/data --out ${WORK_DIR}/rslora
                        --steps 1 --batch-size 4 --eval-every 0 --rslora RESULT_VARIABLE rc ERROR_VARIABLE err OUTPUT_QUIET)
string(FIND "${err}" "PEFT 0.8 and later only" pos)
if(NOT rc EQUAL 0 OR pos EQUAL -1)
  message(FATAL_ERROR "grpo train --rslora: exit ${rc}, no PEFT warning in:\n${err}")
endif()

# Bad input: one clear line, non-zero exit.
file(WRITE ${WORK_DIR}/bad.jsonl "{\"human\": \"hi\", \"robot\": \"yay\", \"emotion\": \"elation\"}\n")
run_fails("bad.jsonl:1" ${GRPO_CLI} eval --policy ${MODEL_DIR}/policy --data ${WORK_DIR}/bad.jsonl)
run_fails("has no config.json" ${GRPO_CLI} eval --policy ${WORK_DIR} --data ${WORK_DIR}/bad.jsonl)
