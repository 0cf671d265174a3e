#pragma once
// Private: loads the grpo_spm module (libsentencepiece behind a C interface, spm_module_api.h) with
// dlopen(RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND). Search order: $GRPO_SPM_MODULE, then the install
// path, then the build-tree path (GRPO_SPM_INSTALL_PATH / GRPO_SPM_BUILD_PATH, set by CMake).

#include <string>
#include <vector>

#include "text/spm_module_api.h"

namespace grpo::text::detail {

struct SpmLibrary {
  std::string path;  ///< The file that was loaded.
  grpo_spm_api_version_fn api_version = nullptr;
  grpo_spm_train_fn train = nullptr;
  grpo_spm_train_kwargs_fn train_kwargs = nullptr;
  grpo_spm_load_fn load = nullptr;
  grpo_spm_free_fn free = nullptr;
  grpo_spm_piece_size_fn piece_size = nullptr;
  grpo_spm_encode_fn encode = nullptr;
  grpo_spm_encode_pieces_fn encode_pieces = nullptr;
  grpo_spm_normalize_fn normalize = nullptr;
  grpo_spm_decode_fn decode = nullptr;

  /// The process-wide module, loaded on first use and never unloaded. Throws std::runtime_error
  /// listing every path tried with dlerror()'s message when none loads (and again on each call).
  static const SpmLibrary& get();
  /// Whether get() would succeed; `why` receives its error message otherwise.
  static bool available(std::string* why = nullptr);
};

/// The candidate paths, in search order (empty entries removed).
std::vector<std::string> spm_module_candidates();

/// Size of the error buffers passed to the module.
inline constexpr std::size_t kSpmErrorCapacity = 4096;

}  // namespace grpo::text::detail
