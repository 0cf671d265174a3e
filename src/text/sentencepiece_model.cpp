// Parsing and serialization of SentencePiece's ModelProto (see the layout in sentencepiece.hpp).

#include <fstream>
#include <iterator>
#include <stdexcept>

#include "grpo/text/sentencepiece.hpp"
#include "text/protobuf_wire.hpp"

namespace grpo::text {
namespace {

using detail::WireReader;
using detail::WireType;
using detail::WireWriter;

// ModelProto field numbers.
constexpr std::uint32_t kPieces = 1, kTrainerSpec = 2, kNormalizerSpec = 3, kDenormalizerSpec = 5;

std::int32_t to_int32(std::uint64_t v) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(v)); }

SentencePieceModel::Piece parse_piece(std::string_view bytes, std::size_t base, const std::string& source) {
  WireReader r(bytes, base, source, "ModelProto.SentencePiece");
  SentencePieceModel::Piece p;
  std::uint32_t n;
  WireType t;
  while (r.next_field(n, t)) {
    switch (n) {
      case 1:
        r.expect(n, t, WireType::kLengthDelimited);
        p.piece = std::string(r.read_bytes());
        break;
      case 2:
        r.expect(n, t, WireType::kFixed32);
        p.score = r.read_float();
        break;
      case 3: {
        r.expect(n, t, WireType::kVarint);
        const std::int32_t v = to_int32(r.read_varint());
        if (v < 1 || v > 6) r.fail_field("unknown piece type " + std::to_string(v));
        p.type = static_cast<PieceType>(v);
        break;
      }
      default: r.skip(n, t);
    }
  }
  return p;
}

void parse_trainer_spec(std::string_view bytes, std::size_t base, const std::string& source,
                        SentencePieceModel::TrainerSpec& s) {
  WireReader r(bytes, base, source, "TrainerSpec");
  std::uint32_t n;
  WireType t;
  auto varint = [&]() {
    r.expect(n, t, WireType::kVarint);
    return r.read_varint();
  };
  auto string = [&]() {
    r.expect(n, t, WireType::kLengthDelimited);
    return std::string(r.read_bytes());
  };
  while (r.next_field(n, t)) {
    switch (n) {
      case 3: s.model_type = to_int32(varint()); break;
      case 4: s.vocab_size = to_int32(varint()); break;
      case 10:
        r.expect(n, t, WireType::kFixed32);
        s.character_coverage = r.read_float();
        break;
      case 24: s.treat_whitespace_as_suffix = varint() != 0; break;
      case 25: s.split_digits = varint() != 0; break;
      case 30: s.control_symbols.push_back(string()); break;
      case 31: s.user_defined_symbols.push_back(string()); break;
      case 33: s.hard_vocab_limit = varint() != 0; break;
      case 35: s.byte_fallback = varint() != 0; break;
      case 40: s.unk_id = to_int32(varint()); break;
      case 41: s.bos_id = to_int32(varint()); break;
      case 42: s.eos_id = to_int32(varint()); break;
      case 43: s.pad_id = to_int32(varint()); break;
      case 44: s.unk_surface = string(); break;
      case 45: s.unk_piece = string(); break;
      case 46: s.bos_piece = string(); break;
      case 47: s.eos_piece = string(); break;
      case 48: s.pad_piece = string(); break;
      default: r.skip(n, t);
    }
  }
}

void parse_normalizer_spec(std::string_view bytes, std::size_t base, const std::string& source, const char* name,
                           SentencePieceModel::NormalizerSpec& s) {
  WireReader r(bytes, base, source, name);
  std::uint32_t n;
  WireType t;
  while (r.next_field(n, t)) {
    switch (n) {
      case 1:
        r.expect(n, t, WireType::kLengthDelimited);
        s.name = std::string(r.read_bytes());
        break;
      case 2:
        r.expect(n, t, WireType::kLengthDelimited);
        s.precompiled_charsmap = std::string(r.read_bytes());
        break;
      case 3:
        r.expect(n, t, WireType::kVarint);
        s.add_dummy_prefix = r.read_varint() != 0;
        break;
      case 4:
        r.expect(n, t, WireType::kVarint);
        s.remove_extra_whitespaces = r.read_varint() != 0;
        break;
      case 5:
        r.expect(n, t, WireType::kVarint);
        s.escape_whitespaces = r.read_varint() != 0;
        break;
      case 6:
        r.expect(n, t, WireType::kLengthDelimited);
        s.normalization_rule_tsv = std::string(r.read_bytes());
        break;
      default: r.skip(n, t);
    }
  }
}

void write_normalizer_spec(WireWriter& out, std::uint32_t number, const SentencePieceModel::NormalizerSpec& s) {
  WireWriter w;
  if (!s.name.empty()) w.bytes_field(1, s.name);
  if (!s.precompiled_charsmap.empty()) w.bytes_field(2, s.precompiled_charsmap);
  w.bool_field(3, s.add_dummy_prefix);
  w.bool_field(4, s.remove_extra_whitespaces);
  w.bool_field(5, s.escape_whitespaces);
  if (!s.normalization_rule_tsv.empty()) w.bytes_field(6, s.normalization_rule_tsv);
  out.bytes_field(number, w.bytes());
}

}  // namespace

SentencePieceModel SentencePieceModel::parse(std::string_view bytes, const std::string& source) {
  SentencePieceModel model;
  WireReader r(bytes, 0, source, "ModelProto");
  std::uint32_t n;
  WireType t;
  while (r.next_field(n, t)) {
    std::size_t at = 0;
    switch (n) {
      case kPieces: {
        r.expect(n, t, WireType::kLengthDelimited);
        const auto payload = r.read_bytes(&at);
        model.pieces.push_back(parse_piece(payload, at, source));
        break;
      }
      case kTrainerSpec: {  // a repeated singular message merges, as in protobuf
        r.expect(n, t, WireType::kLengthDelimited);
        const auto payload = r.read_bytes(&at);
        parse_trainer_spec(payload, at, source, model.trainer_spec);
        break;
      }
      case kNormalizerSpec: {
        r.expect(n, t, WireType::kLengthDelimited);
        const auto payload = r.read_bytes(&at);
        parse_normalizer_spec(payload, at, source, "NormalizerSpec", model.normalizer_spec);
        break;
      }
      case kDenormalizerSpec: {
        r.expect(n, t, WireType::kLengthDelimited);
        const auto payload = r.read_bytes(&at);
        if (!model.denormalizer_spec) model.denormalizer_spec = SentencePieceModel::NormalizerSpec{};
        parse_normalizer_spec(payload, at, source, "denormalizer NormalizerSpec", *model.denormalizer_spec);
        break;
      }
      default: r.skip(n, t);
    }
  }
  return model;
}

SentencePieceModel SentencePieceModel::read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open SentencePiece model " + path);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw std::runtime_error("cannot read SentencePiece model " + path);
  return parse(bytes, path);
}

std::string SentencePieceModel::serialize() const {
  WireWriter out;
  for (const auto& p : pieces) {
    WireWriter w;
    w.bytes_field(1, p.piece);
    w.float_field(2, p.score);
    w.varint_field(3, static_cast<std::uint64_t>(p.type));
    out.bytes_field(kPieces, w.bytes());
  }
  {
    const auto& s = trainer_spec;
    WireWriter w;
    w.varint_field(3, static_cast<std::uint64_t>(static_cast<std::uint32_t>(s.model_type)));
    w.int32_field(4, s.vocab_size);
    w.float_field(10, s.character_coverage);
    w.bool_field(24, s.treat_whitespace_as_suffix);
    w.bool_field(25, s.split_digits);
    for (const auto& c : s.control_symbols) w.bytes_field(30, c);
    for (const auto& u : s.user_defined_symbols) w.bytes_field(31, u);
    w.bool_field(33, s.hard_vocab_limit);
    w.bool_field(35, s.byte_fallback);
    w.int32_field(40, s.unk_id);
    w.int32_field(41, s.bos_id);
    w.int32_field(42, s.eos_id);
    w.int32_field(43, s.pad_id);
    w.bytes_field(44, s.unk_surface);
    w.bytes_field(45, s.unk_piece);
    w.bytes_field(46, s.bos_piece);
    w.bytes_field(47, s.eos_piece);
    w.bytes_field(48, s.pad_piece);
    out.bytes_field(kTrainerSpec, w.bytes());
  }
  write_normalizer_spec(out, kNormalizerSpec, normalizer_spec);
  if (denormalizer_spec) write_normalizer_spec(out, kDenormalizerSpec, *denormalizer_spec);
  return out.bytes();
}

}  // namespace grpo::text
