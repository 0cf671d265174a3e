#pragma once
/// \file
/// The DeBERTa-v3 tokenizer (Hugging Face DebertaV2Tokenizer, slow path, transformers 4.27) on top
/// of our own SentencePieceProcessor: no libsentencepiece, safe next to libtorch.
///
/// Layout: single `[CLS] A [SEP]`, pair `[CLS] A [SEP] B [SEP]`. The special ids come from the
/// model's pieces [PAD], [CLS], [SEP], [UNK] (0, 1, 2, 3 in DeBERTa-v3); [MASK] is not a piece of
/// spm.model, so, as Hugging Face adds it, it gets the id size() (128000 for v3). Literal special
/// tokens in the text ("[CLS]", "[SEP]", "[PAD]", "[UNK]", "[MASK]") become their ids, and the
/// whitespace around them is stripped, before the rest goes to SentencePiece piece by piece.
///
/// Example:
///
///     auto tok = grpo::text::DebertaTokenizer::load("spm.model");
///     auto ids = tok.encode("I am happy!");        // {1, ..., 2}
///     auto batch = tok.batch({grpo::text::format_turn("hi", "hello"), "how are you?"});
///     // batch.input_ids / batch.attention_mask: [2, L], right-padded with tok.pad_id()

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "grpo/text/sentencepiece.hpp"
#include "grpo/text/token_batch.hpp"

namespace grpo::text {

/// Settings of DebertaTokenizer.
///
/// Example:
///
///     grpo::text::DebertaTokenizerOptions options;
///     options.max_length = 128;  // truncate longer turns
///     auto tok = grpo::text::DebertaTokenizer::load("spm.model", options);
struct DebertaTokenizerOptions {
  /// Longest sequence, special tokens included; longer inputs are truncated (longest first for
  /// pairs). At least 2 for single texts and 3 for pairs.
  std::int64_t max_length = 512;
  /// do_lower_case: lower-cases the text (not the special tokens) before SentencePiece. Covers
  /// ASCII, Latin-1, Latin Extended-A, Greek and Cyrillic; other characters are left as they are
  /// (Python's str.lower covers all of Unicode). DeBERTa-v3 uses false.
  bool lower_case = false;
  /// Split literal special tokens out of the text (Hugging Face always does).
  bool split_special_tokens = true;
};

/// DeBERTa-v3 tokenization into ids. Immutable, cheap to copy, thread-safe.
///
/// Example:
///
///     grpo::text::DebertaTokenizerOptions options;
///     options.max_length = 128;
///     auto tok = grpo::text::DebertaTokenizer::load("spm.model", options);
///     tok.encode_pair("HUMAN: hi", "ROBOT: hello");  // {1, ..., 2, ..., 2}
class DebertaTokenizer {
 public:
  /// Loads the SentencePiece model at `spm_path`. Throws std::runtime_error naming the file when
  /// it cannot be read or lacks one of the pieces [PAD], [CLS], [SEP], [UNK].
  static DebertaTokenizer load(const std::string& spm_path, DebertaTokenizerOptions options = {});
  /// Same from an already loaded model.
  static DebertaTokenizer from_processor(SentencePieceProcessor spm, DebertaTokenizerOptions options = {});

  /// Pieces of `text` without [CLS]/[SEP] and without truncation; literal special tokens appear as
  /// themselves. Throws std::invalid_argument when the text yields no token (empty or blank).
  std::vector<std::string> tokenize(std::string_view text) const;
  /// Ids of tokenize(text) (no special tokens added, no truncation). Same errors.
  std::vector<std::int64_t> token_ids(std::string_view text) const;
  /// `[CLS] text [SEP]`, truncated to max_length.
  std::vector<std::int64_t> encode(std::string_view text) const;
  /// `[CLS] first [SEP] second [SEP]`, truncated longest-first to max_length.
  std::vector<std::int64_t> encode_pair(std::string_view first, std::string_view second) const;
  /// token_type_ids of encode_pair: 0 for `[CLS] first [SEP]`, 1 for `second [SEP]` (DeBERTa-v3
  /// ignores them; provided for completeness).
  std::vector<std::int64_t> pair_token_type_ids(std::string_view first, std::string_view second) const;

  /// encode() of each text, right-padded with pad_id() to the longest row. Throws
  /// std::invalid_argument for an empty list or a text without tokens (naming its row).
  TokenBatch batch(const std::vector<std::string>& texts) const;
  /// encode_pair() of each pair, padded likewise.
  TokenBatch batch_pairs(const std::vector<std::pair<std::string, std::string>>& pairs) const;

  /// Text of `ids`; special tokens ([CLS], [SEP], [PAD], [MASK]) are dropped when
  /// `skip_special_tokens`, else written as their strings. Throws std::out_of_range for an id
  /// outside [0, vocab_size()).
  std::string decode(const std::vector<std::int64_t>& ids, bool skip_special_tokens = true) const;

  std::int64_t pad_id() const { return pad_id_; }
  std::int64_t cls_id() const { return cls_id_; }
  std::int64_t sep_id() const { return sep_id_; }
  std::int64_t unk_id() const { return unk_id_; }
  std::int64_t mask_id() const { return mask_id_; }
  /// Number of ids: the model's pieces plus [MASK] when it is added (len(tokenizer) in Python).
  std::int64_t vocab_size() const { return vocab_size_; }

  const DebertaTokenizerOptions& options() const { return options_; }
  const SentencePieceProcessor& sentencepiece() const { return spm_; }

 private:
  DebertaTokenizer(SentencePieceProcessor spm, DebertaTokenizerOptions options);
  /// (piece, id) of `text`, special tokens split out.
  std::vector<std::pair<std::string, std::int64_t>> split_and_encode(std::string_view text) const;
  std::vector<std::int64_t> checked_ids(std::string_view text, const char* what) const;
  TokenBatch pad(const std::vector<std::vector<std::int64_t>>& rows) const;

  SentencePieceProcessor spm_;
  DebertaTokenizerOptions options_;
  std::int64_t pad_id_ = 0, cls_id_ = 1, sep_id_ = 2, unk_id_ = 3, mask_id_ = 0, vocab_size_ = 0;
  std::vector<std::pair<std::string, std::int64_t>> special_tokens_;  // literal string -> id
};

/// One dialogue turn as the emotion classifier reads it: "HUMAN: {human} ROBOT: {robot}".
/// Throws std::invalid_argument when `human` is empty or only whitespace (the robot's reply may be
/// empty).
std::string format_turn(std::string_view human, std::string_view robot);

}  // namespace grpo::text
