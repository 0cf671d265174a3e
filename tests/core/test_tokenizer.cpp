// DebertaTokenizer: special ids, layouts, truncation, padding, special-token splitting, errors,
// format_turn; on a hand-made model (exact ids) and on a trained one against libsentencepiece.

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "grpo/text/reference_sentencepiece.hpp"
#include "grpo/text/sentencepiece.hpp"
#include "grpo/text/tokenizer.hpp"
#include "test_util.hpp"

#include "spm_support.hpp"

namespace {

using grpo::text::DebertaTokenizer;
using grpo::text::DebertaTokenizerOptions;
using grpo::text::PieceType;
using grpo::text::ReferenceSentencePiece;
using grpo::text::SentencePieceModel;
using grpo::text::SentencePieceProcessor;
using Ids = std::vector<std::int64_t>;

using grpo::test::spm::have_reference;

// A DeBERTa-v3-shaped model: [PAD] [CLS] [SEP] [UNK], then a few words; identity normalizer.
SentencePieceModel deberta_like_model() {
  SentencePieceModel m;
  auto& ts = m.trainer_spec;
  ts.pad_id = 0, ts.bos_id = 1, ts.eos_id = 2, ts.unk_id = 3;
  ts.pad_piece = "[PAD]", ts.bos_piece = "[CLS]", ts.eos_piece = "[SEP]", ts.unk_piece = "[UNK]";
  m.normalizer_spec.name = "identity";
  const std::string ws = "\xE2\x96\x81";
  m.pieces = {{"[PAD]", 0, PieceType::kControl}, {"[CLS]", 0, PieceType::kControl},
              {"[SEP]", 0, PieceType::kControl}, {"[UNK]", 0, PieceType::kUnknown},
              {ws, -2, PieceType::kNormal},          {ws + "hello", -1, PieceType::kNormal},  // 5
              {ws + "world", -1, PieceType::kNormal}, {ws + "i", -1, PieceType::kNormal},     // 6, 7
              {ws + "am", -1, PieceType::kNormal},    {ws + "happy", -1, PieceType::kNormal}, // 8, 9
              {"!", -1, PieceType::kNormal}};                                                 // 10
  for (char c = 'a'; c <= 'z'; ++c) m.pieces.push_back({std::string(1, c), -3, PieceType::kNormal});  // 11..36
  return m;
}

DebertaTokenizer handmade(DebertaTokenizerOptions options = {}) {
  return DebertaTokenizer::from_processor(SentencePieceProcessor::from_model(deberta_like_model(), "deberta-like"), options);
}

}  // namespace

TEST_CASE("DebertaTokenizer reads the special ids from the model and adds [MASK]") {
  const auto tok = handmade();
  CHECK(tok.pad_id() == 0);
  CHECK(tok.cls_id() == 1);
  CHECK(tok.sep_id() == 2);
  CHECK(tok.unk_id() == 3);
  CHECK(tok.mask_id() == 37);  // not a piece: the next id, as Hugging Face adds it
  CHECK(tok.vocab_size() == 38);
  CHECK(tok.options().max_length == 512);
}

TEST_CASE("single and pair layouts") {
  const auto tok = handmade();
  CHECK(tok.encode("hello world") == Ids{1, 5, 6, 2});
  CHECK(tok.encode("i am happy!") == Ids{1, 7, 8, 9, 10, 2});
  CHECK(tok.token_ids("hello world") == Ids{5, 6});
  CHECK(tok.tokenize("hello world") == std::vector<std::string>{"\xE2\x96\x81hello", "\xE2\x96\x81world"});
  CHECK(tok.encode_pair("hello", "world") == Ids{1, 5, 2, 6, 2});
  CHECK(tok.pair_token_type_ids("hello", "happy world") == Ids{0, 0, 0, 1, 1, 1});
  CHECK(tok.encode("xyz") == Ids{1, 4, 34, 35, 36, 2});  // ▁ x y z
  CHECK(tok.encode("hello \xE2\x98\x83\xE2\x98\x83") == Ids{1, 5, 4, 3, 2});  // ☃☃: one [UNK]
}

TEST_CASE("truncation to max_length, longest first for pairs") {
  DebertaTokenizerOptions o;
  o.max_length = 5;
  auto tok = handmade(o);
  CHECK(tok.encode("hello world hello world") == Ids{1, 5, 6, 5, 2});
  CHECK(tok.encode("hello") == Ids{1, 5, 2});
  o.max_length = 7;  // 4 + 2 tokens, budget 4: the longer loses 2
  tok = handmade(o);
  CHECK(tok.encode_pair("hello world i am", "happy world") == Ids{1, 5, 6, 2, 9, 6, 2});
  o.max_length = 6;  // 3 + 3 tokens, budget 3: the second loses first (2), then the first (1)
  tok = handmade(o);
  CHECK(tok.encode_pair("hello world i", "am happy world") == Ids{1, 5, 6, 2, 8, 2});
  o.max_length = 9;  // 5 + 1 tokens, budget 6: nothing to remove
  tok = handmade(o);
  CHECK(tok.encode_pair("hello world i am happy", "world") == Ids{1, 5, 6, 7, 8, 9, 2, 6, 2});
  o.max_length = 8;  // budget 5: only the first (longer) loses one
  tok = handmade(o);
  CHECK(tok.encode_pair("hello world i am happy", "world") == Ids{1, 5, 6, 7, 8, 2, 6, 2});
  o.max_length = 3;
  tok = handmade(o);
  CHECK(tok.encode_pair("hello", "world") == Ids{1, 2, 2});
  o.max_length = 2;
  tok = handmade(o);
  CHECK(tok.encode("hello world") == Ids{1, 2});
  CHECK_THROWS_WITH_AS(tok.encode_pair("hello", "world"), doctest::Contains("max_length 2 cannot hold a pair"),
                       std::invalid_argument);
  o.max_length = 1;
  CHECK_THROWS_WITH_AS(handmade(o), doctest::Contains("max_length must be at least 2"), std::invalid_argument);
}

TEST_CASE("batch pads on the right with [PAD] and masks the padding") {
  const auto tok = handmade();
  const auto b = tok.batch({"hello", "hello world i", "world"});
  b.validate();
  CHECK(b.batch == 3);
  CHECK(b.length == 5);
  CHECK(b.input_ids == Ids{1, 5, 2, 0, 0, /**/ 1, 5, 6, 7, 2, /**/ 1, 6, 2, 0, 0});
  CHECK(b.attention_mask == Ids{1, 1, 1, 0, 0, /**/ 1, 1, 1, 1, 1, /**/ 1, 1, 1, 0, 0});
  CHECK(b.row_length(0) == 3);
  CHECK(b.row_length(1) == 5);
  const auto p = tok.batch_pairs({{"hello", "world"}, {"i", "am happy"}});
  p.validate();
  CHECK(p.input_ids == Ids{1, 5, 2, 6, 2, 0, /**/ 1, 7, 2, 8, 9, 2});
  CHECK(p.attention_mask == Ids{1, 1, 1, 1, 1, 0, /**/ 1, 1, 1, 1, 1, 1});
}

TEST_CASE("literal special tokens are split out and the whitespace around them is stripped") {
  const auto tok = handmade();
  const auto M = tok.mask_id();
  CHECK(tok.encode("hello [MASK] world") == Ids{1, 5, M, 6, 2});
  CHECK(tok.encode("hello[MASK]world") == Ids{1, 5, M, 6, 2});
  CHECK(tok.encode("hello [SEP] world") == Ids{1, 5, 2, 6, 2});
  CHECK(tok.encode("[CLS] hello") == Ids{1, 1, 5, 2});
  CHECK(tok.encode("  [MASK]  ") == Ids{1, M, 2});
  CHECK(tok.encode("[MASK][MASK]") == Ids{1, M, M, 2});
  CHECK(tok.encode("hello\t[UNK]\nworld") == Ids{1, 5, 3, 6, 2});
  CHECK(tok.encode("hello\xE3\x80\x80[PAD]") == Ids{1, 5, 0, 2});  // U+3000 is whitespace too
  CHECK(tok.tokenize("hello [MASK]") == std::vector<std::string>{"\xE2\x96\x81hello", "[MASK]"});
  // Not special: other spellings go to SentencePiece as text.
  const auto lower = tok.encode("[mask]");
  CHECK(std::find(lower.begin(), lower.end(), M) == lower.end());
  DebertaTokenizerOptions o;
  o.split_special_tokens = false;
  const auto plain = handmade(o).encode("hello [MASK]");
  CHECK(std::find(plain.begin(), plain.end(), M) == plain.end());
}

TEST_CASE("lower_case lower-cases the text but not the special tokens") {
  DebertaTokenizerOptions o;
  o.lower_case = true;
  const auto tok = handmade(o);
  CHECK(tok.encode("HELLO World") == Ids{1, 5, 6, 2});
  CHECK(tok.encode("I AM [MASK]") == Ids{1, 7, 8, tok.mask_id(), 2});
  CHECK(handmade().encode("HELLO") != Ids{1, 5, 2});
}

TEST_CASE("empty texts are refused with a clear message") {
  const auto tok = handmade();
  CHECK_THROWS_WITH_AS(tok.encode(""), "DebertaTokenizer: text is empty", std::invalid_argument);
  CHECK_THROWS_WITH_AS(tok.encode("   \t "), doctest::Contains("is only whitespace"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(tok.encode("\xE3\x80\x80\n"), doctest::Contains("is only whitespace"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(tok.tokenize(""), doctest::Contains("empty"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(tok.encode_pair("hello", ""), doctest::Contains("second text of the pair is empty"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(tok.batch({"hello", ""}), doctest::Contains("row 1"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(tok.batch({}), doctest::Contains("no texts"), std::invalid_argument);
}

TEST_CASE("decode drops or writes the special tokens") {
  const auto tok = handmade();
  CHECK(tok.decode(tok.encode("hello world")) == "hello world");
  CHECK(tok.decode({1, 5, tok.mask_id(), 6, 2, 0}, false) == "[CLS] hello [MASK] world [SEP] [PAD]");
  CHECK(tok.decode({1, 5, 3, 2}) == "hello \xE2\x81\x87 ");
  CHECK_THROWS_AS(tok.decode({tok.vocab_size()}), std::out_of_range);
}

TEST_CASE("format_turn") {
  CHECK(grpo::text::format_turn("I lost my keys", "Oh no!") == "HUMAN: I lost my keys ROBOT: Oh no!");
  CHECK(grpo::text::format_turn("hi", "") == "HUMAN: hi ROBOT: ");
  CHECK_THROWS_WITH_AS(grpo::text::format_turn("", "hello"), "format_turn: the human utterance is empty",
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(grpo::text::format_turn(" \t", "hello"), doctest::Contains("only whitespace"),
                       std::invalid_argument);
  CHECK(handmade().encode(grpo::text::format_turn("hello", "world")).size() > 4);
}

TEST_CASE("a model without the DeBERTa special pieces, or a missing file, is refused") {
  SentencePieceModel m;
  m.normalizer_spec.name = "identity";
  m.pieces = {{"<unk>", 0, PieceType::kUnknown}, {"<s>", 0, PieceType::kControl}, {"a", -1, PieceType::kNormal}};
  CHECK_THROWS_WITH_AS(DebertaTokenizer::from_processor(SentencePieceProcessor::from_model(m, "plain.model")),
                       doctest::Contains("plain.model: not a DeBERTa-v3 tokenizer model: it has no piece [PAD]"),
                       std::runtime_error);
  CHECK_THROWS_WITH_AS(DebertaTokenizer::load("/nonexistent/spm.model"), doctest::Contains("/nonexistent/spm.model"),
                       std::runtime_error);
}

TEST_CASE("on a trained model, ids are [CLS] + libsentencepiece's EncodeAsIds + [SEP]") {
  if (!have_reference()) return;
  const auto& path = grpo::test::spm::trained_model("default");
  const auto tok = DebertaTokenizer::load(path);
  const auto ref = ReferenceSentencePiece::load(path);
  CHECK(tok.pad_id() == 0);
  CHECK(tok.cls_id() == 1);
  CHECK(tok.sep_id() == 2);
  CHECK(tok.unk_id() == 3);
  CHECK(tok.mask_id() == ref.size());
  const auto wrap = [](std::vector<int> ids) {
    Ids out{1};
    out.insert(out.end(), ids.begin(), ids.end());
    out.push_back(2);
    return out;
  };
  int compared = 0;
  const auto lines = grpo::test::spm::corpus_lines();
  for (std::size_t i = 0; i < lines.size(); ++i) {
    CAPTURE(lines[i]);
    CHECK(tok.encode(lines[i]) == wrap(ref.encode(lines[i])));
    if (i + 1 < lines.size()) {
      auto expected = wrap(ref.encode(lines[i]));
      const auto second = ref.encode(lines[i + 1]);
      expected.insert(expected.end(), second.begin(), second.end());
      expected.push_back(2);
      CHECK(tok.encode_pair(lines[i], lines[i + 1]) == expected);
    }
    ++compared;
  }
  MESSAGE(compared << " corpus lines compared as single texts and pairs");
  // Special tokens: each side is encoded on its own, without the surrounding spaces.
  auto expected = wrap(ref.encode("I feel"));
  expected.insert(expected.end() - 1, tok.mask_id());
  const auto today = ref.encode("today!");
  expected.insert(expected.end() - 1, today.begin(), today.end());
  CHECK(tok.encode("I feel [MASK] today!") == expected);
  // Characters nmt_nfkc removes (zero-width space, control characters) leave no token.
  CHECK_THROWS_WITH_AS(tok.encode("\xE2\x80\x8B\x01"), doctest::Contains("yields no tokens"), std::invalid_argument);
  // Truncation at the default 512.
  std::string long_text;
  for (int i = 0; i < 400; ++i) long_text += "happy robot ";
  const auto ids = tok.encode(long_text);
  CHECK(ids.size() == 512);
  CHECK(ids.back() == 2);
  const auto full = ref.encode(long_text);
  CHECK(Ids(ids.begin() + 1, ids.end() - 1) == Ids(full.begin(), full.begin() + 510));
}

TEST_CASE("a [MASK] piece in the model is used instead of an added id") {
  if (!have_reference()) return;
  const auto tok = DebertaTokenizer::load(grpo::test::spm::trained_model("user_defined"));
  const auto mask = tok.sentencepiece().find_piece("[MASK]");
  REQUIRE(mask.has_value());
  CHECK(tok.mask_id() == *mask);
  CHECK(tok.vocab_size() == tok.sentencepiece().size());
  const auto ids = tok.encode("a [MASK] b");
  CHECK(std::count(ids.begin(), ids.end(), *mask) == 1);
}
