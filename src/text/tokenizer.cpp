#include "grpo/text/tokenizer.hpp"

#include <algorithm>
#include <stdexcept>

#include "text/utf8.hpp"

namespace grpo::text {
namespace {

// Python's str.isspace() for one code point.
bool is_python_space(std::uint32_t c) {
  return (c >= 0x09 && c <= 0x0D) || (c >= 0x1C && c <= 0x20) || c == 0x85 || c == 0xA0 || c == 0x1680 ||
         (c >= 0x2000 && c <= 0x200A) || c == 0x2028 || c == 0x2029 || c == 0x202F || c == 0x205F || c == 0x3000;
}

// Byte length of the whitespace character at the start of `s`, or 0.
std::size_t leading_space_len(std::string_view s) {
  if (s.empty()) return 0;
  const std::size_t n = detail::valid_char_len(s);
  if (n == 0) return 0;
  return is_python_space(detail::decode_char(s, n)) ? n : 0;
}

// Byte length of the whitespace character at the end of `s`, or 0.
std::size_t trailing_space_len(std::string_view s) {
  for (std::size_t n = 1; n <= 4 && n <= s.size(); ++n) {
    const std::string_view tail = s.substr(s.size() - n);
    if (detail::is_trail_byte(static_cast<unsigned char>(tail[0]))) continue;
    return detail::valid_char_len(tail) == n && is_python_space(detail::decode_char(tail, n)) ? n : 0;
  }
  return 0;
}

std::string_view lstrip(std::string_view s) {
  while (const std::size_t n = leading_space_len(s)) s.remove_prefix(n);
  return s;
}

std::string_view rstrip(std::string_view s) {
  while (const std::size_t n = trailing_space_len(s)) s.remove_suffix(n);
  return s;
}

// Simple (one-to-one) lower-casing of the scripts listed in DebertaTokenizerOptions::lower_case.
std::uint32_t lower_char(std::uint32_t c) {
  if (c >= 'A' && c <= 'Z') return c + 32;
  if (c < 0xC0) return c;
  if ((c >= 0xC0 && c <= 0xDE && c != 0xD7)) return c + 32;
  if (c >= 0x100 && c <= 0x17F) {
    if (c == 0x130) return 'i';  // İ (Python gives "i̇"; close enough for a lower-cased vocabulary)
    if (c == 0x178) return 0xFF;
    if ((c >= 0x139 && c <= 0x148) || (c >= 0x179 && c <= 0x17E)) return c % 2 == 1 ? c + 1 : c;
    if (c == 0x138 || c == 0x149 || c == 0x17F) return c;
    return c % 2 == 0 ? c + 1 : c;
  }
  if (c >= 0x391 && c <= 0x3A9 && c != 0x3A2) return c + 32;
  if (c == 0x386) return 0x3AC;
  if (c >= 0x388 && c <= 0x38A) return c + 37;
  if (c == 0x38C) return 0x3CC;
  if (c == 0x38E || c == 0x38F) return c + 63;
  if (c >= 0x410 && c <= 0x42F) return c + 32;
  if (c >= 0x400 && c <= 0x40F) return c + 80;
  return c;
}

std::string to_lower(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  while (!s.empty()) {
    const std::size_t n = detail::valid_char_len(s);
    if (n == 0) {  // malformed bytes pass through for SentencePiece to handle
      out += s[0];
      s.remove_prefix(1);
      continue;
    }
    detail::append_utf8(out, lower_char(detail::decode_char(s, n)));
    s.remove_prefix(n);
  }
  return out;
}

std::string quoted(std::string_view text) {
  constexpr std::size_t kMax = 60;
  std::string out = "\"" + std::string(text.substr(0, kMax)) + (text.size() > kMax ? "...\"" : "\"");
  return out;
}

}  // namespace

DebertaTokenizer::DebertaTokenizer(SentencePieceProcessor spm, DebertaTokenizerOptions options)
    : spm_(std::move(spm)), options_(options) {
  const std::string& src = spm_.source();
  if (options_.max_length < 2)
    throw std::invalid_argument("DebertaTokenizer: max_length must be at least 2 ([CLS] and [SEP]), got " +
                                std::to_string(options_.max_length));
  const auto required = [&](const char* piece) -> std::int64_t {
    const auto id = spm_.find_piece(piece);
    if (!id)
      throw std::runtime_error(src + ": not a DeBERTa-v3 tokenizer model: it has no piece " + piece +
                               " (expected [PAD], [CLS], [SEP], [UNK])");
    return *id;
  };
  pad_id_ = required("[PAD]");
  cls_id_ = required("[CLS]");
  sep_id_ = required("[SEP]");
  unk_id_ = required("[UNK]");
  vocab_size_ = spm_.size();
  if (const auto mask = spm_.find_piece("[MASK]")) {
    mask_id_ = *mask;
  } else {
    mask_id_ = vocab_size_++;  // added token, as Hugging Face does
  }
  special_tokens_ = {{"[CLS]", cls_id_}, {"[SEP]", sep_id_}, {"[PAD]", pad_id_}, {"[UNK]", unk_id_}, {"[MASK]", mask_id_}};
}

DebertaTokenizer DebertaTokenizer::load(const std::string& spm_path, DebertaTokenizerOptions options) {
  return DebertaTokenizer(SentencePieceProcessor::load(spm_path), options);
}

DebertaTokenizer DebertaTokenizer::from_processor(SentencePieceProcessor spm, DebertaTokenizerOptions options) {
  return DebertaTokenizer(std::move(spm), options);
}

std::vector<std::pair<std::string, std::int64_t>> DebertaTokenizer::split_and_encode(std::string_view text) const {
  // 1. Split at literal special tokens (leftmost, longest).
  struct Chunk {
    std::string_view text;
    std::int64_t special_id;  // -1: ordinary text
    std::string_view special;
  };
  std::vector<Chunk> chunks;
  std::size_t start = 0;
  if (options_.split_special_tokens) {
    for (std::size_t i = 0; i < text.size();) {
      std::size_t best_len = 0;
      const std::pair<std::string, std::int64_t>* best = nullptr;
      for (const auto& st : special_tokens_)
        if (st.first.size() > best_len && text.compare(i, st.first.size(), st.first) == 0) {
          best_len = st.first.size();
          best = &st;
        }
      if (best == nullptr) {
        ++i;
        continue;
      }
      chunks.push_back({text.substr(start, i - start), -1, {}});
      chunks.push_back({{}, best->second, best->first});
      i += best_len;
      start = i;
    }
  }
  chunks.push_back({text.substr(start), -1, {}});

  // 2. Whitespace around a special token is stripped (DebertaV2Tokenizer's special tokens are
  //    plain strings, for which PreTrainedTokenizer.tokenize strips both sides).
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    if (chunks[i].special_id < 0) continue;
    if (i > 0) chunks[i - 1].text = rstrip(chunks[i - 1].text);
    if (i + 1 < chunks.size()) chunks[i + 1].text = lstrip(chunks[i + 1].text);
  }

  // 3. Each remaining piece of text goes through SentencePiece on its own.
  std::vector<std::pair<std::string, std::int64_t>> out;
  for (const auto& c : chunks) {
    if (c.special_id >= 0) {
      out.emplace_back(std::string(c.special), c.special_id);
      continue;
    }
    if (c.text.empty()) continue;
    const std::string lowered = options_.lower_case ? to_lower(c.text) : std::string();
    for (auto& piece : spm_.encode_pieces(options_.lower_case ? std::string_view(lowered) : c.text)) {
      const std::int64_t id = spm_.piece_to_id(piece);  // as Hugging Face: PieceToId of each piece
      out.emplace_back(std::move(piece), id);
    }
  }
  return out;
}

namespace {

// Empty and blank texts are refused before tokenization.
void check_not_blank(std::string_view text, const char* what) {
  if (text.empty()) throw std::invalid_argument(std::string("DebertaTokenizer: ") + what + " is empty");
  if (lstrip(text).empty())
    throw std::invalid_argument(std::string("DebertaTokenizer: ") + what + " " + quoted(text) + " is only whitespace");
}

}  // namespace

std::vector<std::int64_t> DebertaTokenizer::checked_ids(std::string_view text, const char* what) const {
  check_not_blank(text, what);
  std::vector<std::int64_t> ids;
  for (auto& p : split_and_encode(text)) ids.push_back(p.second);
  if (ids.empty())
    throw std::invalid_argument(std::string("DebertaTokenizer: ") + what + " " + quoted(text) +
                                " yields no tokens (only whitespace or characters the normalizer removes)");
  return ids;
}

std::vector<std::string> DebertaTokenizer::tokenize(std::string_view text) const {
  check_not_blank(text, "text");
  std::vector<std::string> pieces;
  for (auto& p : split_and_encode(text)) pieces.push_back(std::move(p.first));
  if (pieces.empty())
    throw std::invalid_argument("DebertaTokenizer: text " + quoted(text) +
                                " yields no tokens (only whitespace or characters the normalizer removes)");
  return pieces;
}

std::vector<std::int64_t> DebertaTokenizer::token_ids(std::string_view text) const { return checked_ids(text, "text"); }

std::vector<std::int64_t> DebertaTokenizer::encode(std::string_view text) const {
  auto ids = checked_ids(text, "text");
  const auto keep = static_cast<std::size_t>(options_.max_length - 2);
  if (ids.size() > keep) ids.resize(keep);
  std::vector<std::int64_t> out;
  out.reserve(ids.size() + 2);
  out.push_back(cls_id_);
  out.insert(out.end(), ids.begin(), ids.end());
  out.push_back(sep_id_);
  return out;
}

namespace {
// Hugging Face's longest_first truncation (truncation_side "right"): take from the longer
// sequence until both are equal, then alternately, the second sequence first.
void truncate_longest_first(std::vector<std::int64_t>& a, std::vector<std::int64_t>& b, std::size_t budget) {
  const std::size_t total = a.size() + b.size();
  if (total <= budget) return;
  const std::size_t remove = total - budget;
  const std::size_t diff = a.size() > b.size() ? a.size() - b.size() : b.size() - a.size();
  const std::size_t first = std::min(diff, remove);
  const std::size_t second = remove - first;
  std::size_t from_a, from_b;
  if (a.size() > b.size()) {
    from_a = first + second / 2;
    from_b = second - second / 2;
  } else {
    from_a = second / 2;
    from_b = first + second - second / 2;
  }
  a.resize(a.size() - std::min(from_a, a.size()));
  b.resize(b.size() - std::min(from_b, b.size()));
}
}  // namespace

std::vector<std::int64_t> DebertaTokenizer::encode_pair(std::string_view first, std::string_view second) const {
  if (options_.max_length < 3)
    throw std::invalid_argument("DebertaTokenizer: max_length " + std::to_string(options_.max_length) +
                                " cannot hold a pair ([CLS] a [SEP] b [SEP] needs at least 3)");
  auto a = checked_ids(first, "first text of the pair");
  auto b = checked_ids(second, "second text of the pair");
  truncate_longest_first(a, b, static_cast<std::size_t>(options_.max_length - 3));
  std::vector<std::int64_t> out;
  out.reserve(a.size() + b.size() + 3);
  out.push_back(cls_id_);
  out.insert(out.end(), a.begin(), a.end());
  out.push_back(sep_id_);
  out.insert(out.end(), b.begin(), b.end());
  out.push_back(sep_id_);
  return out;
}

std::vector<std::int64_t> DebertaTokenizer::pair_token_type_ids(std::string_view first, std::string_view second) const {
  const auto ids = encode_pair(first, second);
  std::vector<std::int64_t> types(ids.size(), 1);
  const auto first_sep = static_cast<std::size_t>(std::find(ids.begin() + 1, ids.end(), sep_id_) - ids.begin());
  std::fill_n(types.begin(), first_sep + 1, 0);
  return types;
}

TokenBatch DebertaTokenizer::pad(const std::vector<std::vector<std::int64_t>>& rows) const {
  TokenBatch batch;
  batch.batch = static_cast<std::int64_t>(rows.size());
  for (const auto& r : rows) batch.length = std::max<std::int64_t>(batch.length, static_cast<std::int64_t>(r.size()));
  const auto n = static_cast<std::size_t>(batch.batch * batch.length);
  batch.input_ids.assign(n, pad_id_);
  batch.attention_mask.assign(n, 0);
  for (std::size_t b = 0; b < rows.size(); ++b) {
    const std::size_t base = b * static_cast<std::size_t>(batch.length);
    std::copy(rows[b].begin(), rows[b].end(), batch.input_ids.begin() + static_cast<std::ptrdiff_t>(base));
    std::fill_n(batch.attention_mask.begin() + static_cast<std::ptrdiff_t>(base), rows[b].size(), 1);
  }
  return batch;
}

TokenBatch DebertaTokenizer::batch(const std::vector<std::string>& texts) const {
  if (texts.empty()) throw std::invalid_argument("DebertaTokenizer::batch: no texts");
  std::vector<std::vector<std::int64_t>> rows;
  rows.reserve(texts.size());
  for (std::size_t i = 0; i < texts.size(); ++i) {
    try {
      rows.push_back(encode(texts[i]));
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("DebertaTokenizer::batch: row " + std::to_string(i) + ": " + e.what());
    }
  }
  return pad(rows);
}

TokenBatch DebertaTokenizer::batch_pairs(const std::vector<std::pair<std::string, std::string>>& pairs) const {
  if (pairs.empty()) throw std::invalid_argument("DebertaTokenizer::batch_pairs: no pairs");
  std::vector<std::vector<std::int64_t>> rows;
  rows.reserve(pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    try {
      rows.push_back(encode_pair(pairs[i].first, pairs[i].second));
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("DebertaTokenizer::batch_pairs: row " + std::to_string(i) + ": " + e.what());
    }
  }
  return pad(rows);
}

std::string DebertaTokenizer::decode(const std::vector<std::int64_t>& ids, bool skip_special_tokens) const {
  std::string out;
  std::vector<int> run;
  const auto flush = [&] {
    if (run.empty()) return;
    if (!out.empty()) out += ' ';
    out += spm_.decode(run);
    run.clear();
  };
  for (const std::int64_t id : ids) {
    if (id < 0 || id >= vocab_size_)
      throw std::out_of_range("DebertaTokenizer::decode: id " + std::to_string(id) + " outside [0, " +
                              std::to_string(vocab_size_) + ")");
    const auto special = std::find_if(special_tokens_.begin(), special_tokens_.end(),
                                      [&](const auto& st) { return st.second == id && st.second != unk_id_; });
    if (special != special_tokens_.end()) {
      if (skip_special_tokens) continue;
      flush();
      if (!out.empty()) out += ' ';
      out += special->first;
      continue;
    }
    run.push_back(static_cast<int>(id));
  }
  flush();
  return out;
}

std::string format_turn(std::string_view human, std::string_view robot) {
  if (human.empty()) throw std::invalid_argument("format_turn: the human utterance is empty");
  if (lstrip(human).empty())
    throw std::invalid_argument("format_turn: the human utterance " + quoted(human) + " is only whitespace");
  std::string out;
  out.reserve(human.size() + robot.size() + 15);
  out.append("HUMAN: ").append(human).append(" ROBOT: ").append(robot);
  return out;
}

}  // namespace grpo::text
