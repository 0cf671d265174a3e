#include "grpo/text/reference_sentencepiece.hpp"

#include <cstdint>
#include <stdexcept>

#include "text/spm_library.hpp"

namespace grpo::text {

using detail::kSpmErrorCapacity;
using detail::SpmLibrary;

struct ReferenceSentencePiece::Handle {
  const SpmLibrary* lib = nullptr;
  grpo_spm_processor* processor = nullptr;
  ~Handle() {
    if (processor != nullptr) lib->free(processor);
  }
};

namespace {

// Calls `f(buffer, capacity)` until the buffer is large enough for the whole result.
template <class T, class F>
std::vector<T> call_sized(std::size_t guess, const std::string& what, const std::string& path, F&& f) {
  std::vector<T> buffer(guess);
  std::string error(kSpmErrorCapacity, '\0');
  for (int attempt = 0; attempt < 3; ++attempt) {
    const long long n = f(buffer.data(), buffer.size(), error.data(), error.size());
    if (n < 0) throw std::runtime_error("libsentencepiece " + what + " failed for " + path + ": " + error.c_str());
    if (static_cast<std::size_t>(n) <= buffer.size()) {
      buffer.resize(static_cast<std::size_t>(n));
      return buffer;
    }
    buffer.assign(static_cast<std::size_t>(n), T{});
  }
  throw std::runtime_error("libsentencepiece " + what + " for " + path + ": result size keeps changing");
}

}  // namespace

ReferenceSentencePiece::ReferenceSentencePiece(std::shared_ptr<Handle> handle, std::string path)
    : handle_(std::move(handle)), path_(std::move(path)) {}

ReferenceSentencePiece ReferenceSentencePiece::load(const std::string& path) {
  const SpmLibrary& lib = SpmLibrary::get();
  std::string error(kSpmErrorCapacity, '\0');
  auto handle = std::make_shared<Handle>();
  handle->lib = &lib;
  handle->processor = lib.load(path.c_str(), error.data(), error.size());
  if (handle->processor == nullptr)
    throw std::runtime_error("libsentencepiece cannot load " + path + ": " + error.c_str());
  return ReferenceSentencePiece(std::move(handle), path);
}

bool ReferenceSentencePiece::available(std::string* why) { return SpmLibrary::available(why); }

std::string ReferenceSentencePiece::module_path() { return SpmLibrary::get().path; }

std::vector<int> ReferenceSentencePiece::encode(std::string_view text) const {
  return call_sized<int>(text.size() + 16, "encode", path_, [&](int* out, std::size_t cap, char* err, std::size_t ecap) {
    return handle_->lib->encode(handle_->processor, text.data(), text.size(), out, cap, err, ecap);
  });
}

std::vector<std::string> ReferenceSentencePiece::encode_pieces(std::string_view text) const {
  const auto bytes =
      call_sized<char>(text.size() * 8 + 64, "encode_pieces", path_, [&](char* out, std::size_t cap, char* err, std::size_t ecap) {
        return handle_->lib->encode_pieces(handle_->processor, text.data(), text.size(), out, cap, err, ecap);
      });
  std::vector<std::string> pieces;
  for (std::size_t i = 0; i < bytes.size();) {
    if (bytes.size() - i < 4) throw std::runtime_error("grpo_spm: malformed encode_pieces result");
    std::uint32_t n = 0;
    for (int b = 0; b < 4; ++b) n |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i + b])) << (8 * b);
    i += 4;
    if (bytes.size() - i < n) throw std::runtime_error("grpo_spm: malformed encode_pieces result");
    pieces.emplace_back(bytes.data() + i, n);
    i += n;
  }
  return pieces;
}

std::string ReferenceSentencePiece::normalize(std::string_view text) const {
  const auto bytes =
      call_sized<char>(text.size() * 4 + 16, "normalize", path_, [&](char* out, std::size_t cap, char* err, std::size_t ecap) {
        return handle_->lib->normalize(handle_->processor, text.data(), text.size(), out, cap, err, ecap);
      });
  return std::string(bytes.begin(), bytes.end());
}

std::string ReferenceSentencePiece::decode(const std::vector<int>& ids) const {
  const auto bytes =
      call_sized<char>(ids.size() * 8 + 16, "decode", path_, [&](char* out, std::size_t cap, char* err, std::size_t ecap) {
        return handle_->lib->decode(handle_->processor, ids.data(), ids.size(), out, cap, err, ecap);
      });
  return std::string(bytes.begin(), bytes.end());
}

int ReferenceSentencePiece::size() const { return handle_->lib->piece_size(handle_->processor); }

}  // namespace grpo::text
