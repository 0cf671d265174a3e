// Definitions of spm_support.hpp.

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "grpo/text/reference_sentencepiece.hpp"
#include "grpo/text/trainer.hpp"
#include "spm_support.hpp"
#include <doctest/doctest.h>
#include "test_util.hpp"

namespace grpo::test::spm {

std::vector<std::string> corpus_lines() {
  static const std::vector<std::string> lines = [] {
    std::mt19937 rng(20240611u);  // mt19937's output sequence is fixed by the standard
    const auto pick = [&](const std::vector<std::string>& v) -> const std::string& { return v[rng() % v.size()]; };
    const std::vector<std::string> subjects = {
        "The robot", "A child", "My friend", "The old man", "She", "He", "We", "They", "The café owner",
        "A naïve student", "Everyone", "Nobody", "The teacher", "Our neighbour", "The Straße cleaner",
        "Zoë", "José", "The AI", "A tired nurse", "The dog"};
    const std::vector<std::string> verbs = {"likes", "hates", "sees", "remembers", "paints", "loves", "fears",
                                            "wants", "finds", "builds", "forgets", "admires", "misses", "needs"};
    const std::vector<std::string> objects = {
        "the red ball", "a big house", "music", "rainy days", "Ｆｕｌｌ-width text", "the number ①",
        "pizza 🍕", "coffee ☕", "the sea", "green apples", "an œuvre d'art", "the ﬁnal ﬂight",
        "Ⅻ o'clock", "x² + y²", "ＡＢＣ１２３", "the résumé", "crème brûlée", "Ångström units",
        "こんにちは", "Москва", "the 😀 face", "a café au lait", "naïve art", "the 3rd of May",
        "\"quoted words\"", "(parentheses)", "[brackets]", "hyphen-ated words", "e-mail@example.com"};
    const std::vector<std::string> endings = {".", "!", "?", "...", ", really.", "!!", " (maybe).", " — honestly.",
                                              "?!", ";", ":)", " :-(", " #happy", " 100%."};
    const std::vector<std::string> feelings = {"happy", "sad", "angry", "surprised", "afraid", "disgusted",
                                               "calm", "excited", "bored", "proud"};
    std::vector<std::string> out;
    for (int i = 0; i < 420; ++i) {
      std::string s;
      switch (i % 6) {
        case 0: s = pick(subjects) + " " + pick(verbs) + " " + pick(objects) + pick(endings); break;
        case 1: s = "HUMAN: I feel " + pick(feelings) + " today" + pick(endings) + " ROBOT: Why are you " + pick(feelings) + "?"; break;
        case 2: s = "It costs " + std::to_string(rng() % 1000) + "." + std::to_string(rng() % 100) + " dollars, not " + std::to_string(rng() % 50) + "!"; break;
        case 3: s = pick(subjects) + " said: \"" + pick(objects) + "\"" + pick(endings); break;
        case 4: s = "Why does " + pick(subjects) + " feel so " + pick(feelings) + " about " + pick(objects) + "?"; break;
        default: s = pick(feelings) + ", " + pick(feelings) + " and " + pick(feelings) + pick(endings); break;
      }
      if (i % 17 == 0) s = "  " + s + "   ";  // extra spaces for the normalizer
      if (i % 19 == 0) s += "\twith a tab";
      out.push_back(s);
    }
    return out;
  }();
  return lines;
}

std::vector<std::string> odd_strings() {
  std::vector<std::string> v = {
      "", " ", "   ", "\t", "\n", "\r\n", " \t\n ", "  leading", "trailing  ", "  both  ", "a  b   c",
      "multiple     inner      spaces", "tab\tseparated\tvalues", "new\nline", "carriage\rreturn", "\v\f",
      "Hello, world!", "!!!", "...", "?!?!", "—", "(parentheses) [brackets] {braces}", "\"quotes\" 'single' `back`",
      "café", "naïve", "Ｆｕｌｌ－ｗｉｄｔｈ", "ＡＢＣ　ｄｅｆ", "①②③", "⑳", "ﬁ ﬂ ﬃ", "Ⅻ", "x²", "½", "™ ℃ ㎏ №",
      "ｶﾀｶﾅ", "ｱｲｳ", "e\xCC\x81", "\xC3\xA9", "Å", "Ω", "ﬀ", "😀", "😀😃😄", "👍🏽", "👨‍👩‍👧", "🇯🇵",
      "☃", "snowman ☃ here", "☃☃☃ three", "☃ ☃", "𝔘𝔫𝔦𝔠𝔬𝔡𝔢", "𝟙𝟚𝟛", "中文字符", "漢字かなカナ",
      "العربية", "עברית", "हिन्दी", "ภาษาไทย", "한국어", "Ελληνικά", "Русский язык",
      "\xE3\x80\x80ideographic\xE3\x80\x80space", "\xC2\xA0nbsp\xC2\xA0", "zero\xE2\x80\x8Bwidth", "soft\xC2\xADhyphen",
      "\xE2\x80\x8B", "\xEF\xBB\xBF" "bom", "\xE2\x80\xA8line sep", "\xC2\x85next line",
      // Malformed UTF-8: stray bytes, truncated sequences, overlong forms, surrogates, > U+10FFFF.
      "\xFF", "abc\xFF" "def", "\xC3", "x\xC3", "\xE2\x82", "\xE2\x82x", "\xF0\x9F\x98", "\x80\x80", "\xC0\xAF",
      "\xE0\x80\xAF", "\xED\xA0\x80", "\xF4\x90\x80\x80", "\xF8\x88\x80\x80\x80", "\xFE\xFF", "\xEF\xBF\xBD",
      "caf\xE9", std::string("nul\0byte", 8), std::string("\0", 1), std::string(" \0 ", 3),
      "\x01\x02\x03 control", "\x1B[31mansi\x1B[0m",
      // Pieces and special strings as text.
      "\xE2\x96\x81", "\xE2\x96\x81\xE2\x96\x81 x", " \xE2\x96\x81 ", "a\xE2\x96\x81" "b", "[CLS]", "[SEP] [PAD]",
      "[MASK]", "<unk>", "<s>", "</s>", "<pad>", "[UNK]", "<0x41>", "HUMAN: hi ROBOT: hello",
      "1234567890", "3.14159", "1,000,000", "-42", "2024-06-11", "12:30", "#hashtag", "@mention",
      "http://example.com/path?q=1&r=2", "C++17", "a_b-c.d", "UPPER lower MiXeD", "ALL CAPS SENTENCE!",
      "I'm", "don't", "y'all'd've", "Mr. Smith Jr.", "e.g. i.e.", "$100", "€50", "£3", "¥1000",
  };
  // Long inputs.
  std::string long_words;
  for (int i = 0; i < 400; ++i) long_words += (i % 3 ? "happy " : "robot ");
  v.push_back(long_words);
  v.push_back(std::string(3000, 'a'));
  v.push_back(std::string(500, ' ') + "x" + std::string(500, ' '));
  std::string snowmen;
  for (int i = 0; i < 300; ++i) snowmen += "\xE2\x98\x83";  // a long run of unknown characters
  v.push_back(snowmen);
  std::string mixed;
  for (int i = 0; i < 200; ++i) mixed += "caf\xC3\xA9\xE2\x98\x83 \xEF\xBC\xA6";
  v.push_back(mixed);
  return v;
}

std::string corpus_file() {
  static TempDir dir;
  static const std::string path = [] {
    std::string text;
    for (const auto& l : corpus_lines()) text += l + "\n";
    const auto p = (dir / "corpus.txt").string();
    write_file(p, text);
    return p;
  }();
  return path;
}

text::SentencePieceTrainerOptions trainer_options(const std::string& variant, const std::string& prefix) {
  text::SentencePieceTrainerOptions o;
  o.inputs = {corpus_file()};
  o.model_prefix = prefix;
  o.vocab_size = 400;
  if (variant == "default") {
  } else if (variant == "user_defined") {
    o.user_defined_symbols = {"<emo>", "[MASK]", "HUMAN:", "ROBOT:", "caf", "\xE2\x98\x83"};  // ☃ too
  } else if (variant == "byte_fallback") {
    o.byte_fallback = true;
    o.vocab_size = 600;
  } else if (variant == "identity") {
    o.normalization_rule_name = "identity";
  } else if (variant == "nfkc_cf") {
    o.normalization_rule_name = "nmt_nfkc_cf";
  } else if (variant == "keep_whitespace") {
    o.remove_extra_whitespaces = false;
  } else if (variant == "no_dummy_prefix") {
    o.add_dummy_prefix = false;
  } else if (variant == "suffix") {
    o.treat_whitespace_as_suffix = true;
  } else if (variant == "split_digits") {
    o.split_digits = true;
    o.character_coverage = 0.995;  // rare characters become unknown
  } else if (variant == "bpe") {
    o.model_type = text::SentencePieceModelType::kBpe;
  } else {
    throw std::invalid_argument("unknown test model variant " + variant);
  }
  return o;
}

const std::string& trained_model(const std::string& variant) {
  static TempDir dir;
  static std::mutex mutex;
  static std::map<std::string, std::string> cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(variant);
  if (it == cache.end())
    it = cache.emplace(variant, text::train_sentencepiece(trainer_options(variant, (dir / variant).string()))).first;
  return it->second;
}

bool have_reference() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  constexpr bool sanitizer_build = true;
#else
  constexpr bool sanitizer_build = false;
#endif
  std::string why;
  if (text::ReferenceSentencePiece::available(&why)) return true;
  if (sanitizer_build) {
    MESSAGE("skipped under a sanitizer: " << why);
    return false;
  }
  FAIL("libsentencepiece module unavailable: " << why);
  return false;
}

}  // namespace grpo::test::spm
