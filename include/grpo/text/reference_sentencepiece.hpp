#pragma once
/// \file
/// libsentencepiece itself (Debian's 0.1.97), reached through the grpo_spm module that grpo_core
/// loads at run time with dlopen(RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND). It is the reference our
/// own SentencePieceProcessor is checked against, id for id; production code uses
/// SentencePieceProcessor, which needs no module.
///
/// The module is searched for in this order: the file named by the environment variable
/// GRPO_SPM_MODULE, the installed module (<libdir>/grpo/libgrpo_spm.so), the one in the build tree.
/// It cannot be loaded in builds with AddressSanitizer or ThreadSanitizer (RTLD_DEEPBIND).
///
/// Example:
///
///     if (grpo::text::ReferenceSentencePiece::available()) {
///       auto ref = grpo::text::ReferenceSentencePiece::load("spm.model");
///       auto ids = ref.encode("Hello world");  // same as SentencePieceProcessor::encode
///     }

#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::text {

/// A libsentencepiece SentencePieceProcessor. Methods are const and may be called from several
/// threads (libsentencepiece's processor is thread-safe for encoding and decoding).
class ReferenceSentencePiece {
 public:
  /// Loads `path` with libsentencepiece. Throws std::runtime_error when the module cannot be
  /// loaded (the message lists every path tried with dlerror()) or when libsentencepiece refuses
  /// the file (its status message and the path).
  static ReferenceSentencePiece load(const std::string& path);

  /// Whether the module can be loaded; `why` receives the reason when it cannot.
  static bool available(std::string* why = nullptr);
  /// The file of the loaded module (loads it; throws like load()).
  static std::string module_path();

  /// EncodeAsIds.
  std::vector<int> encode(std::string_view text) const;
  /// EncodeAsPieces.
  std::vector<std::string> encode_pieces(std::string_view text) const;
  /// The normalized text: the concatenation of the encoded pieces, with byte-fallback pieces
  /// turned back into their bytes (0.1.97 exposes no normalizer of its own).
  std::string normalize(std::string_view text) const;
  /// DecodeIds. Throws std::runtime_error for an id libsentencepiece rejects.
  std::string decode(const std::vector<int>& ids) const;
  /// GetPieceSize.
  int size() const;
  const std::string& path() const { return path_; }

 private:
  struct Handle;
  ReferenceSentencePiece(std::shared_ptr<Handle> handle, std::string path);
  std::shared_ptr<Handle> handle_;
  std::string path_;
};

}  // namespace grpo::text
