#pragma once
// The files of the source tree that the apps fall back on when no flag names another. The tree's
// absolute path is compiled into apps/tree_paths.cpp alone, a unit without libtorch or a precompiled
// header (apps/CMakeLists.txt): every other unit of the apps is then the same object in any clone,
// which the compiler cache shares between clones (cmake/CompilerCache.cmake), and the one unit a
// clone in another folder must compile takes a fraction of a second.

namespace grpo::apps {

/// datasets/pretrained/tiny-wordnet: the committed pretrained encoder `grpo default-model` starts from.
const char* default_encoder_dir();

/// datasets/behaviors/cozmo.jsonl: the behaviours `grpo-robot` shows without --behaviors.
const char* default_behaviors_file();

}  // namespace grpo::apps
