#include "tree_paths.hpp"

#ifndef GRPO_SOURCE_DIR
#error "GRPO_SOURCE_DIR must be set by apps/CMakeLists.txt"
#endif

namespace grpo::apps {

const char* default_encoder_dir() { return GRPO_SOURCE_DIR "/datasets/pretrained/tiny-wordnet"; }

const char* default_behaviors_file() { return GRPO_SOURCE_DIR "/datasets/behaviors/cozmo.jsonl"; }

}  // namespace grpo::apps
