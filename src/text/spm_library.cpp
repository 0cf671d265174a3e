#include "text/spm_library.hpp"

#include <dlfcn.h>

#include <cstdlib>
#include <stdexcept>

#ifndef GRPO_SPM_BUILD_PATH
#define GRPO_SPM_BUILD_PATH ""
#endif
#ifndef GRPO_SPM_INSTALL_PATH
#define GRPO_SPM_INSTALL_PATH ""
#endif

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define GRPO_SPM_UNDER_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define GRPO_SPM_UNDER_SANITIZER 1
#endif
#endif

namespace grpo::text::detail {

std::vector<std::string> spm_module_candidates() {
  std::vector<std::string> out;
  if (const char* env = std::getenv("GRPO_SPM_MODULE"); env != nullptr && *env != '\0') out.emplace_back(env);
  for (const char* p : {GRPO_SPM_INSTALL_PATH, GRPO_SPM_BUILD_PATH})
    if (*p != '\0') out.emplace_back(p);
  return out;
}

namespace {

struct LoadResult {
  SpmLibrary library;
  std::string error;  // empty on success
};

template <class Fn>
bool bind(void* handle, const char* name, Fn& fn, std::string& missing) {
  fn = reinterpret_cast<Fn>(dlsym(handle, name));
  if (fn == nullptr) {
    missing += missing.empty() ? name : std::string(", ") + name;
    return false;
  }
  return true;
}

LoadResult load_module() {
  LoadResult result;
#ifdef GRPO_SPM_UNDER_SANITIZER
  result.error =
      "the grpo_spm module (libsentencepiece) cannot be loaded in a build with AddressSanitizer or "
      "ThreadSanitizer: it needs dlopen(RTLD_DEEPBIND), which the sanitizer runtimes do not support";
  return result;
#else
  const auto candidates = spm_module_candidates();
  std::string tried;
  for (const auto& path : candidates) {
    dlerror();
    void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND);
    if (handle == nullptr) {
      const char* e = dlerror();
      tried += "\n  " + path + ": " + (e ? e : "dlopen failed");
      continue;
    }
    SpmLibrary& lib = result.library;
    std::string missing;
    bind(handle, "grpo_spm_api_version", lib.api_version, missing);
    bind(handle, "grpo_spm_train", lib.train, missing);
    bind(handle, "grpo_spm_train_kwargs", lib.train_kwargs, missing);
    bind(handle, "grpo_spm_load", lib.load, missing);
    bind(handle, "grpo_spm_free", lib.free, missing);
    bind(handle, "grpo_spm_piece_size", lib.piece_size, missing);
    bind(handle, "grpo_spm_encode", lib.encode, missing);
    bind(handle, "grpo_spm_encode_pieces", lib.encode_pieces, missing);
    bind(handle, "grpo_spm_normalize", lib.normalize, missing);
    bind(handle, "grpo_spm_decode", lib.decode, missing);
    if (!missing.empty()) {
      tried += "\n  " + path + ": loaded, but it lacks " + missing;
      dlclose(handle);
      lib = SpmLibrary{};
      continue;
    }
    if (const int v = lib.api_version(); v != GRPO_SPM_API_VERSION) {
      tried += "\n  " + path + ": API version " + std::to_string(v) + ", expected " +
               std::to_string(GRPO_SPM_API_VERSION) + " (a module from another build?)";
      dlclose(handle);
      lib = SpmLibrary{};
      continue;
    }
    lib.path = path;
    return result;  // deliberately never dlclose()d: processors may live until exit
  }
  result.error = "cannot load the grpo_spm module (libsentencepiece behind a C interface). ";
  if (candidates.empty()) {
    result.error += "No path to try: set GRPO_SPM_MODULE to the file libgrpo_spm.so.";
  } else {
    result.error += "Tried, in order ($GRPO_SPM_MODULE, install path, build path):" + tried;
  }
  return result;
#endif
}

const LoadResult& loaded() {
  // Loaded once; a failure is remembered too (the paths do not change within a process).
  static const LoadResult result = load_module();
  return result;
}

}  // namespace

const SpmLibrary& SpmLibrary::get() {
  const auto& r = loaded();
  if (!r.error.empty()) throw std::runtime_error(r.error);
  return r.library;
}

bool SpmLibrary::available(std::string* why) {
  const auto& r = loaded();
  if (why != nullptr) *why = r.error;
  return r.error.empty();
}

}  // namespace grpo::text::detail
