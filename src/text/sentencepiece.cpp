// The unigram SentencePiece processor. Mirrors libsentencepiece 0.1.97: ModelInterface's vocabulary
// checks, unigram::Model::EncodeOptimized (Viterbi over byte positions), PopulateSentencePieceText
// (unknown runs merged, byte fallback) and SentencePieceProcessor::Decode.

#include "grpo/text/sentencepiece.hpp"

#include <algorithm>
#include <cfloat>
#include <cstdint>
#include <cstdio>
#include <map>
#include <unordered_map>
#include <stdexcept>

#include "text/byte_trie.hpp"
#include "text/normalizer.hpp"
#include "text/utf8.hpp"

namespace grpo::text {

using detail::ByteTrie;
using detail::escape_bytes;

struct SentencePieceProcessor::Impl {
  std::string source;
  SentencePieceModel model;
  ByteTrie vocab;                                       // NORMAL, USER_DEFINED and UNUSED pieces
  std::map<std::string, int, std::less<>> reserved;    // UNKNOWN, CONTROL and BYTE pieces
  std::unique_ptr<detail::Normalizer> normalizer;
  std::unique_ptr<detail::Normalizer> denormalizer;
  int model_unk_id = -1;  // the UNKNOWN piece: what the lattice emits for an unknown character
  float min_score = FLT_MAX;
  float max_score = FLT_MIN;  // sic: libsentencepiece starts from FLT_MIN (smallest positive float)
  int byte_ids[256] = {};

  const SentencePieceModel::Piece& piece(int id) const {
    if (id < 0 || id >= static_cast<int>(model.pieces.size()))
      throw std::out_of_range(source + ": piece id " + std::to_string(id) + " is out of range [0, " +
                              std::to_string(model.pieces.size()) + ")");
    return model.pieces[static_cast<std::size_t>(id)];
  }

  std::optional<int> find(std::string_view p) const {
    if (auto it = reserved.find(p); it != reserved.end()) return it->second;
    if (auto v = vocab.find(p)) return *v;
    return std::nullopt;
  }
  int piece_to_id(std::string_view p) const {
    const auto id = find(p);
    return id ? *id : model_unk_id;
  }

  // (piece, id) of the best segmentation of `normalized`.
  std::vector<std::pair<std::string_view, int>> viterbi(std::string_view normalized) const;
  // SentencePieceText pieces of `text`: (piece, id).
  std::vector<std::pair<std::string, int>> encode(std::string_view text) const;
  std::string decode(const std::vector<std::string>& pieces) const;
};

namespace {

[[noreturn]] void model_error(const std::string& source, const std::string& what) {
  throw std::runtime_error(source + ": invalid SentencePiece model: " + what);
}

const char* model_type_name(int t) {
  switch (t) {
    case 1: return "unigram";
    case 2: return "bpe";
    case 3: return "word";
    case 4: return "char";
  }
  return "unknown";
}

std::string byte_piece(unsigned char b) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "<0x%02X>", static_cast<unsigned>(b));
  return buf;
}

// The byte of a "<0xXX>" piece (upper-case hex, as ByteToPiece writes), or -1.
int piece_to_byte(std::string_view p) {
  if (p.size() != 6 || p.substr(0, 3) != "<0x" || p[5] != '>') return -1;
  int v = 0;
  for (char c : p.substr(3, 2)) {
    v *= 16;
    if (c >= '0' && c <= '9') {
      v += c - '0';
    } else if (c >= 'A' && c <= 'F') {
      v += c - 'A' + 10;
    } else {
      return -1;
    }
  }
  return v;
}

}  // namespace

std::vector<std::pair<std::string_view, int>> SentencePieceProcessor::Impl::viterbi(std::string_view normalized) const {
  std::vector<std::pair<std::string_view, int>> result;
  if (normalized.empty()) return result;

  // best[i]: the best path covering normalized[0, i). Scores follow libsentencepiece's types
  // exactly (a float path score, candidates summed in double because the user-defined bonus is a
  // double expression) so that ties and near-ties resolve the same way.
  struct Best {
    int id = -1;
    float score = 0.0f;
    int starts_at = -1;
  };
  const int size = static_cast<int>(normalized.size());
  const float unk_score = min_score - 10.0f;
  std::vector<Best> best(static_cast<std::size_t>(size) + 1);

  int starts_at = 0;
  while (starts_at < size) {
    const float till_here = best[static_cast<std::size_t>(starts_at)].score;
    bool has_single_node = false;
    const int mblen = std::min<int>(static_cast<int>(detail::one_char_len(static_cast<unsigned char>(normalized[static_cast<std::size_t>(starts_at)]))),
                                    size - starts_at);
    std::int32_t node = ByteTrie::kRoot;
    for (std::size_t key_pos = static_cast<std::size_t>(starts_at); key_pos < normalized.size();) {
      node = vocab.child(node, static_cast<unsigned char>(normalized[key_pos]));
      if (node == ByteTrie::kNone) break;
      ++key_pos;
      const std::int32_t id = vocab.value(node);
      if (id == ByteTrie::kNone) continue;
      const auto& p = model.pieces[static_cast<std::size_t>(id)];
      if (p.type == PieceType::kUnused) continue;
      const std::size_t length = key_pos - static_cast<std::size_t>(starts_at);  // in bytes
      const double score = p.type == PieceType::kUserDefined
                               ? static_cast<double>(static_cast<float>(length) * max_score) - 0.1
                               : static_cast<double>(p.score);
      const double candidate = score + static_cast<double>(till_here);
      Best& target = best[key_pos];
      if (target.starts_at == -1 || candidate > static_cast<double>(target.score)) {
        target.score = static_cast<float>(candidate);
        target.starts_at = starts_at;
        target.id = id;
      }
      if (!has_single_node && length == static_cast<std::size_t>(mblen)) has_single_node = true;
    }
    if (!has_single_node) {
      Best& target = best[static_cast<std::size_t>(starts_at + mblen)];
      const float candidate = unk_score + till_here;
      if (target.starts_at == -1 || candidate > target.score) {
        target.score = candidate;
        target.starts_at = starts_at;
        target.id = model_unk_id;
      }
    }
    starts_at += mblen;
  }

  for (int ends_at = size; ends_at > 0;) {
    const Best& b = best[static_cast<std::size_t>(ends_at)];
    if (b.starts_at < 0) throw std::logic_error(source + ": Viterbi found no path ending at byte " + std::to_string(ends_at));
    result.emplace_back(normalized.substr(static_cast<std::size_t>(b.starts_at), static_cast<std::size_t>(ends_at - b.starts_at)), b.id);
    ends_at = b.starts_at;
  }
  std::reverse(result.begin(), result.end());
  return result;
}

std::vector<std::pair<std::string, int>> SentencePieceProcessor::Impl::encode(std::string_view text) const {
  const std::string normalized = normalizer->normalize(text);
  std::vector<std::pair<std::string, int>> out;
  bool is_prev_unk = false;
  for (const auto& [piece, id] : viterbi(normalized)) {
    const bool is_unk = model.pieces[static_cast<std::size_t>(id)].type == PieceType::kUnknown;
    if (is_unk && model.trainer_spec.byte_fallback) {
      for (char c : piece) {
        const auto b = static_cast<unsigned char>(c);
        out.emplace_back(byte_piece(b), byte_ids[b]);
      }
    } else if (is_unk && is_prev_unk) {
      out.back().first.append(piece);  // a run of unknown characters is one unknown piece
    } else {
      out.emplace_back(std::string(piece), id);
    }
    is_prev_unk = is_unk;
  }
  return out;
}

std::string SentencePieceProcessor::Impl::decode(const std::vector<std::string>& pieces) const {
  const auto& spec = model.normalizer_spec;
  std::vector<int> ids;
  ids.reserve(pieces.size());
  for (const auto& p : pieces) ids.push_back(piece_to_id(p));

  std::string text;
  const auto type_of = [&](int id) { return model.pieces[static_cast<std::size_t>(id)].type; };

  // Bytes of consecutive byte pieces form UTF-8; a malformed byte becomes U+FFFD.
  const auto flush_bytes = [&](std::size_t begin, std::size_t end) {
    std::string bytes;
    for (std::size_t i = begin; i < end; ++i) bytes += static_cast<char>(piece_to_byte(pieces[i]));
    std::string_view rest = bytes;
    while (!rest.empty()) {
      const std::size_t n = detail::valid_char_len(rest);
      if (n == 0) {
        text.append(detail::kReplacementChar);
        rest.remove_prefix(1);
      } else {
        text.append(rest.substr(0, n));
        rest.remove_prefix(n);
      }
    }
  };

  // One non-byte piece. Returns whether it consumed a leading U+2581 that counts as the
  // beginning-of-sentence space.
  const auto decode_piece = [&](std::string_view piece, int id, bool is_bos_ws, std::string& decoded) {
    decoded.clear();
    const PieceType t = type_of(id);
    if (t == PieceType::kControl) return false;
    if (t == PieceType::kUnknown) {
      if (model.pieces[static_cast<std::size_t>(id)].piece == piece) {
        decoded = model.trainer_spec.unk_surface;
      } else {
        decoded = std::string(piece);
      }
      return false;
    }
    bool has_bos_ws = false;
    if (is_bos_ws && (spec.add_dummy_prefix || spec.remove_extra_whitespaces)) {
      if (piece.substr(0, detail::kSpaceSymbol.size()) == detail::kSpaceSymbol) {
        piece.remove_prefix(detail::kSpaceSymbol.size());
        has_bos_ws = true;
      }
      if (spec.remove_extra_whitespaces) has_bos_ws = false;  // then every leading space goes
    }
    for (std::size_t i = 0; i < piece.size();) {
      if (piece.substr(i, detail::kSpaceSymbol.size()) == detail::kSpaceSymbol) {
        decoded += ' ';
        i += detail::kSpaceSymbol.size();
      } else {
        decoded += piece[i++];
      }
    }
    return has_bos_ws;
  };

  std::size_t byte_start = 0;
  bool is_bos_ws = true;
  bool bos_ws_seen = false;
  std::string decoded;
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    if (type_of(ids[i]) == PieceType::kByte) continue;
    flush_bytes(byte_start, i);
    if (bos_ws_seen || !text.empty()) is_bos_ws = false;
    byte_start = i + 1;
    bos_ws_seen = decode_piece(pieces[i], ids[i], is_bos_ws, decoded);
    text += decoded;
  }
  flush_bytes(byte_start, pieces.size());

  if (denormalizer) text = denormalizer->normalize(text);
  return text;
}

SentencePieceProcessor::SentencePieceProcessor(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

SentencePieceProcessor SentencePieceProcessor::load(const std::string& path) {
  return from_model(SentencePieceModel::read(path), path);
}

SentencePieceProcessor SentencePieceProcessor::from_bytes(std::string_view bytes, const std::string& source_name) {
  return from_model(SentencePieceModel::parse(bytes, source_name), source_name);
}

SentencePieceProcessor SentencePieceProcessor::from_model(SentencePieceModel model, const std::string& source_name) {
  auto impl = std::make_shared<Impl>();
  impl->source = source_name;
  const std::string& src = impl->source;

  const int type = model.trainer_spec.model_type;
  if (type != static_cast<int>(SentencePieceModelType::kUnigram))
    model_error(src, std::string("model_type is ") + model_type_name(type) + " (" + std::to_string(type) +
                         "); only unigram models are supported");
  if (model.pieces.empty()) model_error(src, "no pieces");
  if (model.pieces.size() > static_cast<std::size_t>(INT32_MAX)) model_error(src, "too many pieces");

  // The checks of ModelInterface::InitializePieces.
  std::vector<std::pair<std::string, std::int32_t>> vocab_entries;
  std::unordered_map<std::string_view, int> vocab_ids;  // views into model.pieces, which stay in place
  vocab_ids.reserve(model.pieces.size());
  vocab_entries.reserve(model.pieces.size());
  std::vector<std::string> user_defined;
  bool byte_found[256] = {};
  const bool byte_fallback = model.trainer_spec.byte_fallback;
  for (std::size_t i = 0; i < model.pieces.size(); ++i) {
    const auto& sp = model.pieces[i];
    const int id = static_cast<int>(i);
    const auto where = [&] { return "piece " + std::to_string(id) + " '" + escape_bytes(sp.piece) + "'"; };
    if (sp.piece.size() >= 8000) model_error(src, where() + " is too long (" + std::to_string(sp.piece.size()) + " bytes)");
    if (sp.piece.empty()) model_error(src, "piece " + std::to_string(id) + " is empty");
    if (sp.piece.find('\0') != std::string::npos) model_error(src, where() + " contains a NUL byte");
    const bool is_normal = sp.type == PieceType::kNormal || sp.type == PieceType::kUserDefined ||
                           sp.type == PieceType::kUnused;
    if (is_normal) {
      if (!vocab_ids.emplace(sp.piece, id).second)
        model_error(src, where() + " is already defined (id " + std::to_string(vocab_ids.at(sp.piece)) + ")");
      vocab_entries.emplace_back(sp.piece, id);
    } else if (!impl->reserved.emplace(sp.piece, id).second) {
      model_error(src, where() + " is already defined (id " + std::to_string(impl->reserved[sp.piece]) + ")");
    }
    if (sp.type == PieceType::kUserDefined) user_defined.push_back(sp.piece);
    if (sp.type == PieceType::kUnknown) {
      if (impl->model_unk_id >= 0)
        model_error(src, where() + ": a second unknown piece (the first is id " + std::to_string(impl->model_unk_id) + ")");
      impl->model_unk_id = id;
    }
    if (sp.type == PieceType::kByte) {
      if (!byte_fallback) model_error(src, "byte " + where() + " although byte_fallback is false");
      const int b = piece_to_byte(sp.piece);
      if (b < 0) model_error(src, "byte " + where() + " is not of the form <0xXX>");
      byte_found[b] = true;
      impl->byte_ids[b] = id;
    }
    if (sp.type == PieceType::kNormal) {
      impl->min_score = std::min(impl->min_score, sp.score);
      impl->max_score = std::max(impl->max_score, sp.score);
    }
  }
  if (impl->model_unk_id < 0) model_error(src, "no piece of type UNKNOWN");
  if (byte_fallback) {
    for (int b = 0; b < 256; ++b)
      if (!byte_found[b]) model_error(src, "byte_fallback is true but there is no byte piece " + byte_piece(static_cast<unsigned char>(b)));
  }
  if (vocab_entries.empty()) model_error(src, "no normal, user-defined or unused pieces");
  impl->vocab = ByteTrie(std::move(vocab_entries));

  impl->normalizer = std::make_unique<detail::Normalizer>(
      model.normalizer_spec, model.trainer_spec.treat_whitespace_as_suffix, user_defined, src);
  if (model.denormalizer_spec && !model.denormalizer_spec->precompiled_charsmap.empty())
    impl->denormalizer = std::make_unique<detail::Normalizer>(*model.denormalizer_spec, false, std::vector<std::string>{}, src);
  impl->model = std::move(model);
  return SentencePieceProcessor(std::move(impl));
}

std::vector<int> SentencePieceProcessor::encode(std::string_view text) const {
  std::vector<int> ids;
  for (auto& p : impl_->encode(text)) ids.push_back(p.second);
  return ids;
}

std::vector<std::string> SentencePieceProcessor::encode_pieces(std::string_view text) const {
  std::vector<std::string> pieces;
  for (auto& p : impl_->encode(text)) pieces.push_back(std::move(p.first));
  return pieces;
}

std::string SentencePieceProcessor::normalize(std::string_view text) const { return impl_->normalizer->normalize(text); }

std::string SentencePieceProcessor::decode(const std::vector<int>& ids) const {
  std::vector<std::string> pieces;
  pieces.reserve(ids.size());
  for (int id : ids) pieces.push_back(impl_->piece(id).piece);
  return impl_->decode(pieces);
}

std::string SentencePieceProcessor::decode_pieces(const std::vector<std::string>& pieces) const {
  return impl_->decode(pieces);
}

int SentencePieceProcessor::size() const { return static_cast<int>(impl_->model.pieces.size()); }

int SentencePieceProcessor::piece_to_id(std::string_view piece) const { return impl_->piece_to_id(piece); }

std::optional<int> SentencePieceProcessor::find_piece(std::string_view piece) const { return impl_->find(piece); }

const std::string& SentencePieceProcessor::id_to_piece(int id) const { return impl_->piece(id).piece; }

float SentencePieceProcessor::score(int id) const { return impl_->piece(id).score; }

PieceType SentencePieceProcessor::type(int id) const { return impl_->piece(id).type; }

namespace {
// trainer_spec's piece names fall back to the defaults when empty (ModelInterface::unk_piece()...).
std::string_view or_default(const std::string& s, std::string_view d) { return s.empty() ? d : std::string_view(s); }
}  // namespace

int SentencePieceProcessor::unk_id() const {
  const int id = piece_to_id(or_default(impl_->model.trainer_spec.unk_piece, "<unk>"));
  return is_unknown(id) ? id : -1;
}

int SentencePieceProcessor::bos_id() const {
  const int id = piece_to_id(or_default(impl_->model.trainer_spec.bos_piece, "<s>"));
  return is_control(id) ? id : -1;
}

int SentencePieceProcessor::eos_id() const {
  const int id = piece_to_id(or_default(impl_->model.trainer_spec.eos_piece, "</s>"));
  return is_control(id) ? id : -1;
}

int SentencePieceProcessor::pad_id() const {
  const int id = piece_to_id(or_default(impl_->model.trainer_spec.pad_piece, "<pad>"));
  return is_control(id) ? id : -1;
}

const SentencePieceModel& SentencePieceProcessor::model() const { return impl_->model; }

const std::string& SentencePieceProcessor::source() const { return impl_->source; }

}  // namespace grpo::text
