#pragma once
/// \file
/// Our own reader of SentencePiece `.model` files and a unigram encoder/decoder that gives the same
/// ids as libsentencepiece 0.1.97 (checked id for id by the tests). It does not link
/// libsentencepiece, so it can live in a process with libtorch.
///
/// File format: a `.model` file is one serialized protobuf message `ModelProto`
/// (sentencepiece_model.proto, proto2). The fields read here, by number:
///
///     ModelProto      1 pieces: repeated SentencePiece   2 trainer_spec: TrainerSpec
///                     3 normalizer_spec: NormalizerSpec   5 denormalizer_spec: NormalizerSpec
///                     (4 self_test_data and unknown fields are skipped)
///     SentencePiece   1 piece: string   2 score: float   3 type: enum (NORMAL=1 UNKNOWN=2
///                     CONTROL=3 USER_DEFINED=4 UNUSED=5 BYTE=6; default NORMAL)
///     TrainerSpec     3 model_type (UNIGRAM=1 BPE=2 WORD=3 CHAR=4)   4 vocab_size
///                     10 character_coverage   24 treat_whitespace_as_suffix   25 split_digits
///                     30 control_symbols   31 user_defined_symbols   33 hard_vocab_limit
///                     35 byte_fallback   40 unk_id   41 bos_id   42 eos_id   43 pad_id
///                     44 unk_surface   45 unk_piece   46 bos_piece   47 eos_piece   48 pad_piece
///     NormalizerSpec  1 name   2 precompiled_charsmap: bytes   3 add_dummy_prefix (default true)
///                     4 remove_extra_whitespaces (default true)   5 escape_whitespaces (default
///                     true)   6 normalization_rule_tsv
///
/// Wire format: each field is a varint key `(number << 3) | wire_type`; wire types 0 varint,
/// 1 fixed 64-bit, 2 length-delimited, 3/4 group start/end, 5 fixed 32-bit (floats are
/// little-endian IEEE-754). Unknown fields of every wire type are skipped; a truncated or malformed
/// file raises std::runtime_error naming the file and the byte offset.
///
/// `precompiled_charsmap` layout: uint32 little-endian N, then N bytes of a Darts-clone
/// double-array trie (uint32 little-endian units), then a blob of NUL-terminated replacement
/// strings; the trie maps a byte sequence to the offset of its replacement in the blob.
///
/// Example:
///
///     auto spm = grpo::text::SentencePieceProcessor::load("spm.model");
///     std::vector<int> ids = spm.encode("Hello world!");   // e.g. {8774, 296, 300}
///     std::string text = spm.decode(ids);                   // "Hello world!"

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::text {

/// The type of a vocabulary entry (ModelProto.SentencePiece.Type).
enum class PieceType : int {
  kNormal = 1,       ///< An ordinary subword.
  kUnknown = 2,      ///< The unknown piece (exactly one per model).
  kControl = 3,      ///< Control symbols such as <s> / [CLS]: never produced by encoding.
  kUserDefined = 4,  ///< Always kept as one piece wherever it occurs in the text.
  kUnused = 5,       ///< In the vocabulary but never produced by encoding.
  kByte = 6,         ///< <0xXX> pieces of byte-fallback models.
};

/// TrainerSpec.ModelType.
enum class SentencePieceModelType : int { kUnigram = 1, kBpe = 2, kWord = 3, kChar = 4 };

/// The fields of a `.model` file that this library uses (see the file comment for the layout).
///
/// Example:
///
///     auto model = grpo::text::SentencePieceModel::read("spm.model");
///     std::cout << model.pieces.size() << " pieces, charsmap of "
///               << model.normalizer_spec.precompiled_charsmap.size() << " bytes\n";
struct SentencePieceModel {
  /// One vocabulary entry; its id is its index in `pieces`.
  struct Piece {
    std::string piece;
    float score = 0.0f;
    PieceType type = PieceType::kNormal;
  };

  /// The training settings that change encoding or decoding, plus a few informative ones.
  /// Defaults are the proto defaults.
  struct TrainerSpec {
    int model_type = 1;  ///< Raw TrainerSpec.model_type (SentencePieceModelType).
    int vocab_size = 8000;
    float character_coverage = 0.9995f;
    bool hard_vocab_limit = true;
    bool treat_whitespace_as_suffix = false;
    bool split_digits = false;
    bool byte_fallback = false;
    int unk_id = 0;
    int bos_id = 1;
    int eos_id = 2;
    int pad_id = -1;
    std::string unk_surface = " \xE2\x81\x87 ";  ///< What decode writes for <unk>: " ⁇ ".
    std::string unk_piece = "<unk>";
    std::string bos_piece = "<s>";
    std::string eos_piece = "</s>";
    std::string pad_piece = "<pad>";
    std::vector<std::string> control_symbols;
    std::vector<std::string> user_defined_symbols;
  };

  /// Text normalization settings (NormalizerSpec).
  struct NormalizerSpec {
    std::string name;                  ///< e.g. "nmt_nfkc", "identity".
    std::string precompiled_charsmap;  ///< Empty = no character mapping.
    bool add_dummy_prefix = true;
    bool remove_extra_whitespaces = true;
    bool escape_whitespaces = true;
    std::string normalization_rule_tsv;
  };

  std::vector<Piece> pieces;
  TrainerSpec trainer_spec;
  NormalizerSpec normalizer_spec;
  std::optional<NormalizerSpec> denormalizer_spec;

  /// Parses a serialized ModelProto. `source` names the bytes in error messages. Checks the wire
  /// format only (a model with no pieces parses); SentencePieceProcessor checks the content.
  static SentencePieceModel parse(std::string_view bytes, const std::string& source = "<memory>");
  /// Reads and parses the file at `path`.
  static SentencePieceModel read(const std::string& path);
  /// Serializes the fields held here as a ModelProto (other fields of a parsed file are not kept),
  /// so parse(serialize()) gives back an equal model.
  std::string serialize() const;
};

/// A loaded unigram SentencePiece model: normalizer, Viterbi segmentation and decoder with the
/// behaviour of libsentencepiece 0.1.97's SentencePieceProcessor. Cheap to copy (shared,
/// immutable state); all methods are const and thread-safe.
///
/// Example:
///
///     auto spm = grpo::text::SentencePieceProcessor::load("spm.model");
///     spm.encode_pieces("Hello world");  // {"▁Hello", "▁world"}
///     spm.piece_to_id("▁world");         // 296
///     spm.normalize("  Ｈｅｌｌｏ  world ");  // "▁Hello▁world"
class SentencePieceProcessor {
 public:
  /// Reads `path`. Throws std::runtime_error naming the file when it cannot be read, is malformed,
  /// is not a unigram model, or its vocabulary is inconsistent (no unknown piece, duplicates, ...).
  static SentencePieceProcessor load(const std::string& path);
  /// Same from the bytes of a file; `source_name` names it in errors.
  static SentencePieceProcessor from_bytes(std::string_view bytes, const std::string& source_name = "<memory>");
  /// Same from a parsed model.
  static SentencePieceProcessor from_model(SentencePieceModel model, const std::string& source_name = "<memory>");

  /// Ids of `text` (EncodeAsIds): normalize, segment, merge runs of unknown pieces into one unknown
  /// id (or split them into <0xXX> byte pieces when the model has byte_fallback).
  std::vector<int> encode(std::string_view text) const;
  /// Pieces of `text` (EncodeAsPieces); a merged run of unknown characters is one piece.
  std::vector<std::string> encode_pieces(std::string_view text) const;
  /// The normalized text the segmentation sees (U+2581 for spaces, dummy prefix, charsmap applied).
  std::string normalize(std::string_view text) const;

  /// Text of `ids` (DecodeIds): control pieces dropped, U+2581 -> ' ', the leading space removed,
  /// the unknown piece -> unk_surface (" ⁇ "), byte pieces reassembled into UTF-8 (U+FFFD for a
  /// malformed byte). Throws std::out_of_range for an id outside [0, size()).
  std::string decode(const std::vector<int>& ids) const;
  /// Text of `pieces` (DecodePieces); a piece not in the vocabulary decodes as itself.
  std::string decode_pieces(const std::vector<std::string>& pieces) const;

  /// Number of pieces (ids are 0 .. size()-1).
  int size() const;
  /// The id of `piece`, or the unknown id when it is not in the vocabulary (PieceToId).
  int piece_to_id(std::string_view piece) const;
  /// The id of `piece` if it is in the vocabulary.
  std::optional<int> find_piece(std::string_view piece) const;
  /// The piece of `id`; throws std::out_of_range naming the model for an invalid id.
  const std::string& id_to_piece(int id) const;
  float score(int id) const;
  PieceType type(int id) const;
  bool is_control(int id) const { return type(id) == PieceType::kControl; }
  bool is_unknown(int id) const { return type(id) == PieceType::kUnknown; }
  bool is_byte(int id) const { return type(id) == PieceType::kByte; }

  /// Special ids as SentencePieceProcessor reports them: the id of trainer_spec's unk/bos/eos/pad
  /// piece when it has the right type (unknown for unk, control for the others), else -1.
  int unk_id() const;
  int bos_id() const;
  int eos_id() const;
  int pad_id() const;

  /// The parsed model.
  const SentencePieceModel& model() const;
  /// The file name (or source name) the model came from.
  const std::string& source() const;

 private:
  struct Impl;
  explicit SentencePieceProcessor(std::shared_ptr<const Impl> impl);
  std::shared_ptr<const Impl> impl_;
};

}  // namespace grpo::text
