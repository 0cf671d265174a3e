// The grpo_spm MODULE: the only code that includes sentencepiece headers and links
// libsentencepiece. It exports the C functions of spm_module_api.h (everything else is hidden) and
// is loaded at run time by spm_library.cpp. Used for training tokenizers and as the reference the
// tests check our own encoder against.

#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>

#include <cstdint>
#include <cstring>
#include <exception>
#include <string>
#include <string_view>
#include <type_traits>
#include <unordered_map>
#include <vector>

#include "text/spm_module_api.h"

#define GRPO_SPM_EXPORT extern "C" __attribute__((visibility("default")))

struct grpo_spm_processor {
  sentencepiece::SentencePieceProcessor sp;
};

namespace {

void set_error(char* error, size_t capacity, std::string_view message) {
  if (error == nullptr || capacity == 0) return;
  const size_t n = message.size() < capacity - 1 ? message.size() : capacity - 1;
  std::memcpy(error, message.data(), n);
  error[n] = '\0';
}

// Copies `bytes` into (out, capacity) and returns the full size.
long long put(std::string_view bytes, char* out, size_t capacity) {
  if (out != nullptr) std::memcpy(out, bytes.data(), bytes.size() < capacity ? bytes.size() : capacity);
  return static_cast<long long>(bytes.size());
}

// The byte of a byte-fallback piece "<0xXX>", or -1.
int piece_to_byte(const std::string& p) {
  if (p.size() != 6 || p.compare(0, 3, "<0x") != 0 || p[5] != '>') return -1;
  int v = 0;
  for (int i = 3; i < 5; ++i) {
    const char c = p[static_cast<size_t>(i)];
    v = v * 16 + (c >= '0' && c <= '9' ? c - '0' : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1000);
  }
  return v < 0 ? -1 : v;
}

template <class F>
long long guarded(char* error, size_t error_capacity, F&& f) {
  try {
    return f();
  } catch (const std::exception& e) {
    set_error(error, error_capacity, std::string("exception in grpo_spm: ") + e.what());
  } catch (...) {
    set_error(error, error_capacity, "unknown exception in grpo_spm");
  }
  return GRPO_SPM_EINTERNAL;
}

}  // namespace

GRPO_SPM_EXPORT int grpo_spm_api_version(void) { return GRPO_SPM_API_VERSION; }

GRPO_SPM_EXPORT int grpo_spm_train(const char* args, char* error, size_t error_capacity) {
  return static_cast<int>(guarded(error, error_capacity, [&]() -> long long {
    if (args == nullptr) {
      set_error(error, error_capacity, "null args");
      return GRPO_SPM_EINVALID;
    }
    const auto status = sentencepiece::SentencePieceTrainer::Train(args);
    if (!status.ok()) {
      set_error(error, error_capacity, status.ToString());
      return GRPO_SPM_EFAIL;
    }
    return GRPO_SPM_OK;
  }));
}

GRPO_SPM_EXPORT int grpo_spm_train_kwargs(const char* const* keys, const char* const* values, size_t count,
                                          int set_seed, unsigned int seed, char* error, size_t error_capacity) {
  return static_cast<int>(guarded(error, error_capacity, [&]() -> long long {
    if (count > 0 && (keys == nullptr || values == nullptr)) {
      set_error(error, error_capacity, "null keys or values");
      return GRPO_SPM_EINVALID;
    }
    std::unordered_map<std::string, std::string> kwargs;
    for (size_t i = 0; i < count; ++i) {
      if (keys[i] == nullptr || values[i] == nullptr) {
        set_error(error, error_capacity, "null key or value");
        return GRPO_SPM_EINVALID;
      }
      kwargs[keys[i]] = values[i];
    }
    if (set_seed) sentencepiece::SetRandomGeneratorSeed(seed);
    const auto status = sentencepiece::SentencePieceTrainer::Train(kwargs);
    if (!status.ok()) {
      set_error(error, error_capacity, status.ToString());
      return GRPO_SPM_EFAIL;
    }
    return GRPO_SPM_OK;
  }));
}

GRPO_SPM_EXPORT grpo_spm_processor* grpo_spm_load(const char* path, char* error, size_t error_capacity) {
  grpo_spm_processor* result = nullptr;
  guarded(error, error_capacity, [&]() -> long long {
    if (path == nullptr) {
      set_error(error, error_capacity, "null path");
      return GRPO_SPM_EINVALID;
    }
    auto p = new grpo_spm_processor();
    const auto status = p->sp.Load(path);
    if (!status.ok()) {
      set_error(error, error_capacity, status.ToString());
      delete p;
      return GRPO_SPM_EFAIL;
    }
    result = p;
    return GRPO_SPM_OK;
  });
  return result;
}

GRPO_SPM_EXPORT void grpo_spm_free(grpo_spm_processor* processor) { delete processor; }

GRPO_SPM_EXPORT int grpo_spm_piece_size(const grpo_spm_processor* processor) {
  if (processor == nullptr) return GRPO_SPM_EINVALID;
  return processor->sp.GetPieceSize();
}

GRPO_SPM_EXPORT long long grpo_spm_encode(const grpo_spm_processor* processor, const char* text, size_t text_size,
                                          int* ids, size_t capacity, char* error, size_t error_capacity) {
  return guarded(error, error_capacity, [&]() -> long long {
    if (processor == nullptr || (text == nullptr && text_size > 0)) {
      set_error(error, error_capacity, "null processor or text");
      return GRPO_SPM_EINVALID;
    }
    std::vector<int> out;
    const auto status = processor->sp.Encode(std::string_view(text == nullptr ? "" : text, text_size), &out);
    if (!status.ok()) {
      set_error(error, error_capacity, status.ToString());
      return GRPO_SPM_EFAIL;
    }
    if (ids != nullptr)
      for (size_t i = 0; i < out.size() && i < capacity; ++i) ids[i] = out[i];
    return static_cast<long long>(out.size());
  });
}

namespace {
long long encode_pieces(const grpo_spm_processor* processor, const char* text, size_t text_size,
                        std::vector<std::string>* pieces, std::vector<int>* ids, char* error, size_t error_capacity) {
  if (processor == nullptr || (text == nullptr && text_size > 0)) {
    set_error(error, error_capacity, "null processor or text");
    return GRPO_SPM_EINVALID;
  }
  sentencepiece::ImmutableSentencePieceText spt;
  const auto status = processor->sp.Encode(std::string_view(text == nullptr ? "" : text, text_size), spt.mutable_proto());
  if (!status.ok()) {
    set_error(error, error_capacity, status.ToString());
    return GRPO_SPM_EFAIL;
  }
  for (const auto& p : spt.pieces()) {
    pieces->push_back(p.piece());
    ids->push_back(static_cast<int>(p.id()));
  }
  return GRPO_SPM_OK;
}
}  // namespace

GRPO_SPM_EXPORT long long grpo_spm_encode_pieces(const grpo_spm_processor* processor, const char* text,
                                                 size_t text_size, char* out, size_t capacity, char* error,
                                                 size_t error_capacity) {
  return guarded(error, error_capacity, [&]() -> long long {
    std::vector<std::string> pieces;
    std::vector<int> ids;
    const long long rc = encode_pieces(processor, text, text_size, &pieces, &ids, error, error_capacity);
    if (rc < 0) return rc;
    std::string bytes;
    for (const auto& p : pieces) {
      const auto n = static_cast<std::uint32_t>(p.size());
      for (int i = 0; i < 4; ++i) bytes += static_cast<char>((n >> (8 * i)) & 0xFF);
      bytes += p;
    }
    return put(bytes, out, capacity);
  });
}

GRPO_SPM_EXPORT long long grpo_spm_normalize(const grpo_spm_processor* processor, const char* text, size_t text_size,
                                             char* out, size_t capacity, char* error, size_t error_capacity) {
  return guarded(error, error_capacity, [&]() -> long long {
    std::vector<std::string> pieces;
    std::vector<int> ids;
    const long long rc = encode_pieces(processor, text, text_size, &pieces, &ids, error, error_capacity);
    if (rc < 0) return rc;
    std::string normalized;
    for (size_t i = 0; i < pieces.size(); ++i) {
      const int b = processor->sp.IsByte(ids[i]) ? piece_to_byte(pieces[i]) : -1;
      if (b >= 0) {
        normalized += static_cast<char>(b);
      } else {
        normalized += pieces[i];
      }
    }
    return put(normalized, out, capacity);
  });
}

GRPO_SPM_EXPORT long long grpo_spm_decode(const grpo_spm_processor* processor, const int* ids, size_t count, char* out,
                                          size_t capacity, char* error, size_t error_capacity) {
  return guarded(error, error_capacity, [&]() -> long long {
    if (processor == nullptr || (ids == nullptr && count > 0)) {
      set_error(error, error_capacity, "null processor or ids");
      return GRPO_SPM_EINVALID;
    }
    std::string text;
    const auto status = processor->sp.Decode(std::vector<int>(ids, ids + count), &text);
    if (!status.ok()) {
      set_error(error, error_capacity, status.ToString());
      return GRPO_SPM_EFAIL;
    }
    return put(text, out, capacity);
  });
}

// The exported definitions must match the function-pointer types the loader uses.
static_assert(std::is_same_v<decltype(&grpo_spm_api_version), grpo_spm_api_version_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_train), grpo_spm_train_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_train_kwargs), grpo_spm_train_kwargs_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_load), grpo_spm_load_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_free), grpo_spm_free_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_piece_size), grpo_spm_piece_size_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_encode), grpo_spm_encode_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_encode_pieces), grpo_spm_encode_pieces_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_normalize), grpo_spm_normalize_fn>);
static_assert(std::is_same_v<decltype(&grpo_spm_decode), grpo_spm_decode_fn>);
