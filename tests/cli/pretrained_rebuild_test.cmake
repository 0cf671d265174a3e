# The committed pretrained encoder (datasets/pretrained/tiny-wordnet) is what its README says:
#   1. its files have the SHA-256 sums listed in SHA256SUMS;
#   2. scripts/pretrain-corpus rebuilds the corpus with the listed sum (from Debian's wordnet-base);
#   3. `grpo pretrain` with the options recorded in pretrain.json, on that corpus and the default
#      synthetic set, stopped after the first 100 steps of the schedule, trains a tokenizer with the
#      same pieces and scores and reproduces the recorded training losses at step 100 within 0.2% (floating-point
#      sums round differently between CPUs and thread counts; the order of everything is seeded).
# Inputs: -DGRPO_CLI=... -DSOURCE_DIR=... -DWORK_DIR=...
cmake_minimum_required(VERSION 3.19)  # string(JSON)

set(artefact ${SOURCE_DIR}/datasets/pretrained/tiny-wordnet)
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
endfunction()

# 1. The listed sums.
file(STRINGS ${artefact}/SHA256SUMS lines)
foreach(line IN LISTS lines)
  if(NOT line MATCHES "^([0-9a-f]+)  (.+)$")
    message(FATAL_ERROR "SHA256SUMS: malformed line '${line}'")
  endif()
  set(sum_${CMAKE_MATCH_2} ${CMAKE_MATCH_1})
endforeach()
foreach(f config.json model.safetensors spm.model pretrain.json wordnet-corpus.txt)
  if(NOT DEFINED sum_${f})
    message(FATAL_ERROR "SHA256SUMS lists no sum for ${f}")
  endif()
  if(f STREQUAL "wordnet-corpus.txt")
    continue()  # rebuilt below
  endif()
  file(SHA256 ${artefact}/${f} actual)
  if(NOT actual STREQUAL sum_${f})
    message(FATAL_ERROR "${artefact}/${f}: SHA-256 ${actual}, SHA256SUMS says ${sum_${f}}")
  endif()
endforeach()

# 2. The corpus.
run(${SOURCE_DIR}/scripts/pretrain-corpus ${WORK_DIR}/corpus.txt)
file(SHA256 ${WORK_DIR}/corpus.txt corpus_sum)
if(NOT corpus_sum STREQUAL sum_wordnet-corpus.txt)
  message(FATAL_ERROR "the rebuilt corpus has SHA-256 ${corpus_sum}, SHA256SUMS says ${sum_wordnet-corpus.txt}")
endif()

# 3. A prefix of the run, with the recorded options.
file(READ ${artefact}/pretrain.json record)
string(JSON options GET "${record}" options)
set(args)
foreach(pair "steps;--steps" "batch_size;--batch-size" "max_length;--max-length" "learning_rate;--lr"
             "warmup_fraction;--warmup" "mask_probability;--mask-probability" "generator_layers;--generator-layers"
             "rtd_weight;--rtd-weight" "seed;--seed" "tokenizer_vocab;--vocab" "weight_decay;--weight-decay"
             "max_grad_norm;--max-grad-norm" "held_out_every;--held-out-every")
  list(GET pair 0 key)
  list(GET pair 1 flag)
  string(JSON value GET "${options}" ${key})
  list(APPEND args ${flag} ${value})
endforeach()
string(JSON objective GET "${record}" objective)
string(JSON preset GET "${record}" preset)
# The synthetic turns: the default model's set (README: 10,000 interactions, seed 1; its sft and grpo splits).
run(${GRPO_CLI} synth --out ${WORK_DIR}/data --count 10000 --seed 1)
run(${GRPO_CLI} pretrain --corpus ${WORK_DIR}/corpus.txt --synthetic ${WORK_DIR}/data --out ${WORK_DIR}/pt
    --objective ${objective} --preset ${preset} ${args} --stop-after 100 --eval-every 0)

# The tokenizer: the same pieces and scores (the .model files themselves differ in the training
# paths libsentencepiece records in them). spm_export_vocab is Debian's sentencepiece package.
find_program(SPM_EXPORT_VOCAB spm_export_vocab REQUIRED)
run(${SPM_EXPORT_VOCAB} --model=${WORK_DIR}/pt/spm.model --output=${WORK_DIR}/rebuilt.vocab)
run(${SPM_EXPORT_VOCAB} --model=${artefact}/spm.model --output=${WORK_DIR}/committed.vocab)
file(SHA256 ${WORK_DIR}/rebuilt.vocab rebuilt_vocab)
file(SHA256 ${WORK_DIR}/committed.vocab committed_vocab)
if(NOT rebuilt_vocab STREQUAL committed_vocab)
  message(FATAL_ERROR "the rebuilt tokenizer's pieces or scores differ from the committed spm.model's")
endif()
file(READ ${WORK_DIR}/pt/pretrain.json rebuilt)
string(JSON want GET "${record}" corpus 0 fnv1a64)
string(JSON got GET "${rebuilt}" corpus 0 fnv1a64)
if(NOT want STREQUAL got)
  message(FATAL_ERROR "the rebuilt corpus's FNV-1a ${got} is not the one the encoder was trained on (${want})")
endif()
foreach(key synthetic_texts train_texts held_out_texts vocab_size parameters)
  string(JSON want GET "${record}" ${key})
  string(JSON got GET "${rebuilt}" ${key})
  if(NOT want EQUAL got)
    message(FATAL_ERROR "${key}: rebuilt ${got}, recorded ${want}")
  endif()
endforeach()
string(JSON step GET "${record}" curve 0 step)
string(JSON rebuilt_step GET "${rebuilt}" curve 0 step)
if(NOT step EQUAL 100 OR NOT rebuilt_step EQUAL 100)
  message(FATAL_ERROR "expected the first curve point at step 100 (recorded ${step}, rebuilt ${rebuilt_step})")
endif()
foreach(key train_mlm_loss train_rtd_loss)
  string(JSON want GET "${record}" curve 0 ${key})
  string(JSON got GET "${rebuilt}" curve 0 ${key})
  # |got - want| <= 0.002 * want, in CMake's integer arithmetic on values scaled by 1e6. (An untrained
  # generator's MLM loss, ln 8001 = 8.99, is 1.8% above the recorded 8.83: 2% would not tell them apart.)
  foreach(v want got)
    string(REGEX MATCH "^([0-9]+)(\\.([0-9]*))?$" ok "${${v}}")
    if(NOT ok)
      message(FATAL_ERROR "${key}: '${${v}}' is not a plain decimal")
    endif()
    set(int ${CMAKE_MATCH_1})
    string(SUBSTRING "${CMAKE_MATCH_3}000000" 0 6 frac)
    string(REGEX REPLACE "^0+([0-9])" "\\1" frac "${frac}")
    math(EXPR ${v}_scaled "${int} * 1000000 + ${frac}")
  endforeach()
  math(EXPR diff "${got_scaled} - ${want_scaled}")
  if(diff LESS 0)
    math(EXPR diff "0 - ${diff}")
  endif()
  math(EXPR allowed "${want_scaled} / 500")
  if(diff GREATER allowed)
    message(FATAL_ERROR "${key} at step 100: rebuilt ${got}, recorded ${want} (more than 0.2% apart)")
  endif()
  message(STATUS "${key} at step 100: rebuilt ${got}, recorded ${want}")
endforeach()
