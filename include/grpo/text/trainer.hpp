#pragma once
/// \file
/// Training SentencePiece models with libsentencepiece (through the grpo_spm module, see
/// reference_sentencepiece.hpp). The defaults give the DeBERTa-v3 vocabulary layout:
/// [PAD]=0, [CLS]=1, [SEP]=2, [UNK]=3, then the learned pieces.
///
/// Example:
///
///     grpo::text::SentencePieceTrainerOptions options;
///     options.inputs = {"corpus.txt"};          // one sentence per line
///     options.model_prefix = "out/tiny";        // writes out/tiny.model and out/tiny.vocab
///     options.vocab_size = 300;
///     std::string model_path = grpo::text::train_sentencepiece(options);
///     auto spm = grpo::text::SentencePieceProcessor::load(model_path);

#include <string>
#include <utility>
#include <vector>

#include "grpo/text/sentencepiece.hpp"

namespace grpo::text {

/// Settings of SentencePieceTrainer::Train. Each maps to the spm_train flag of the same name.
///
/// Example:
///
///     grpo::text::SentencePieceTrainerOptions o;
///     o.inputs = {"corpus.txt"};
///     o.model_prefix = "tiny";
///     o.vocab_size = 300;
///     o.user_defined_symbols = {"HUMAN:", "ROBOT:"};
///     o.extra = {{"max_sentence_length", "8192"}};  // any other spm_train flag
struct SentencePieceTrainerOptions {
  std::vector<std::string> inputs;  ///< Corpus files, one sentence per line (required).
  std::string model_prefix;         ///< Output prefix: writes <prefix>.model and <prefix>.vocab (required).
  int vocab_size = 8000;            ///< Target vocabulary size, special pieces included.
  SentencePieceModelType model_type = SentencePieceModelType::kUnigram;
  double character_coverage = 1.0;  ///< Share of characters covered by the alphabet (1.0 = all).
  bool hard_vocab_limit = false;    ///< false: vocab_size is a soft limit (small corpora need this).
  bool byte_fallback = false;       ///< Adds <0x00>..<0xFF> pieces and decomposes unknown characters into them.
  bool split_digits = false;        ///< Every digit its own piece.
  bool treat_whitespace_as_suffix = false;
  std::vector<std::string> user_defined_symbols;  ///< Always one piece wherever they occur.
  std::vector<std::string> control_symbols;       ///< Reserved ids, never produced by encoding.
  std::string normalization_rule_name = "nmt_nfkc";  ///< "nmt_nfkc", "nfkc", "nmt_nfkc_cf", "nfkc_cf", "identity".
  bool add_dummy_prefix = true;
  bool remove_extra_whitespaces = true;
  int max_sentencepiece_length = 16;
  int num_threads = 1;             ///< 1 keeps training deterministic.
  unsigned int random_seed = 0;    ///< Seed of libsentencepiece's random generator (sentence sampling).
  // Special pieces (id -1 disables one; the unknown piece must exist).
  int pad_id = 0;
  std::string pad_piece = "[PAD]";
  int bos_id = 1;
  std::string bos_piece = "[CLS]";
  int eos_id = 2;
  std::string eos_piece = "[SEP]";
  int unk_id = 3;
  std::string unk_piece = "[UNK]";
  /// Further spm_train flags, as (name without "--", value); they override the fields above.
  std::vector<std::pair<std::string, std::string>> extra;
  bool quiet = true;  ///< Silences libsentencepiece's training log (minloglevel=1).
};

/// Trains a model and returns the path of the .model file (model_prefix + ".model"). Throws
/// std::invalid_argument for options that cannot work (no input, a missing input file, a comma in a
/// path or symbol, vocab_size < 1, clashing special ids) and std::runtime_error when
/// libsentencepiece fails (its message) or the module cannot be loaded. Calls are serialized: the
/// trainer keeps global state.
std::string train_sentencepiece(const SentencePieceTrainerOptions& options);

/// The spm_train flags `options` stands for, in a fixed order (what train_sentencepiece passes).
std::vector<std::pair<std::string, std::string>> sentencepiece_trainer_flags(const SentencePieceTrainerOptions& options);

}  // namespace grpo::text
